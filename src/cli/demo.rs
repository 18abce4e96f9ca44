//! `relight demo`: the whole method on the embedded synthetic scene, frame by frame, measured against
//! the truth renderer.
//!
//! Per frame: the sky at that time → a linear (HDR) probe frame through the demo fisheye → 400 weights
//! → pruning → tiled blend → composite onto the camera frame (the scene without the object, rendered
//! by the truth renderer, exposed to 8-bit sRGB with sensor noise). On a few frames the truth
//! renderer also draws the scene *with* the object, and the composite is scored against it.
//!
//! The bundle is cached in `out/bundles/` while the scene is unchanged. Writes into `--out`: `frame_NNNN.png`
//! (composites), `sheet.png` (camera | composite | truth, one row per scored frame), `report.json`.

use super::{bake::cached_bundle, progress};
use anyhow::Context;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::color::srgb_to_linear;
use relight::config::Pipeline;
use relight::env::{Environment, LatLongEnv, MixedSky, open_environment};
use relight::eval::demo::{Tally, contact_sheet, report, scored_frames};
use relight::eval::world::{World, percentile_green};
use relight::image_io::{write_exr_layers, write_png_bytes};
use relight::prune::Pruning;
use std::path::{Path, PathBuf};

/// Demo settings from the command line.
#[derive(Debug, Clone)]
pub struct DemoArgs {
    /// A pipeline file instead of the embedded demo (e.g. pipelines/demo-adaptive.toml).
    pub pipeline: Option<PathBuf>,
    /// Output directory.
    pub out: PathBuf,
    /// Frames to run.
    pub frames: usize,
    /// `day` (the changing sky), a procedural sky name, or a lat-long `.exr` (its
    /// `chromaticities` honoured: converted to linear Rec. 709 / D65).
    pub sky: String,
    /// Degrees the sky turns per frame (for fixed skies and EXR files).
    pub rotate: f64,
    /// Frames scored against the truth renderer.
    pub scored: usize,
    /// Quadrature cells of the truth renderer.
    pub truth_cells: u32,
    /// Also write linear EXR frames.
    pub exr: bool,
    /// The light from the camera frames' shadows instead of the probe.
    pub shadows: bool,
    /// The sun and lamps as sources of their own (`--sun`; the file's `[run] sun` also does it).
    pub sun: bool,
}

fn sky_at(args: &DemoArgs, t: f64, frame: usize) -> anyhow::Result<(Box<dyn Environment>, String)> {
    if args.sky == "day" {
        let s = MixedSky::day(t);
        let seg = s.segment().to_string();
        return Ok((Box::new(s), seg));
    }
    let angle = args.rotate * frame as f64;
    if args.sky.to_ascii_lowercase().ends_with(".exr") {
        let env = LatLongEnv::open(Path::new(&args.sky))?.rotated(angle);
        return Ok((Box::new(env), "sunny".into()));
    }
    // (`--rotate` with a procedural sky was refused before the bake: `check_args`.)
    let seg = if args.sky.starts_with("overcast") {
        "overcast"
    } else {
        "sunny"
    };
    Ok((open_environment(&args.sky)?, seg.into()))
}

/// The demo's arguments that can be wrong, checked before the bake: the sky (a name, a readable
/// EXR, `--rotate` only with an EXR), the output folder, and a scene with real occluders for the
/// light from shadows (`--frames` ≥ 1 is the argument parser's, `check::at_least_one`).
fn check_args(args: &DemoArgs, p: &Pipeline) -> anyhow::Result<()> {
    if args.sky != "day" {
        super::check::sky("--sky", &args.sky)?;
        if args.rotate != 0.0 && !args.sky.to_ascii_lowercase().ends_with(".exr") {
            anyhow::bail!(
                "--rotate {}: --rotate works with lat-long .exr skies; procedural skies take an \
                 azimuth in their name (--sky {})",
                args.rotate,
                args.sky
            );
        }
    }
    if !args.rotate.is_finite() {
        anyhow::bail!(
            "--rotate {}: expected a finite number of degrees",
            args.rotate
        );
    }
    if args.shadows {
        relight::assemble::check_shadow_scene(p)?;
    }
    super::check::output_dir("--out", &args.out)
}

/// Run the demo.
pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let mut p = match &args.pipeline {
        Some(file) => Pipeline::load(file)?,
        None if args.shadows => Pipeline::from_str(
            relight::demo::SHADOWS_PIPELINE,
            Path::new("pipelines/shadows.toml"),
        )?,
        None => Pipeline::demo_adaptive()?,
    };
    if args.sun {
        p.file.run.sun.get_or_insert_with(Default::default);
    }
    check_args(args, &p)?;
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml"))?;
    let frames = args.frames;
    // The file's `[run] pruning` (an error budget of 1 % when it says nothing), as `relight run`.
    let pruning: Pruning = p.file.run.pruning;
    let mut world = world(args, &p, &bundle, &calib)?;
    let mut tally = run_frames(args, &p, &bundle, &mut world, frames)?;
    let light = match bundle.nested() {
        Some(nd) => format!(
            "cut of {} coarse + {} fine cells, {:?}",
            nd.coarse().len(),
            nd.fine().len(),
            world.cut
        ),
        None => format!("{} cells, pruned by {pruning:?}", bundle.sources()),
    };
    let light_source = if args.shadows { "shadows" } else { "probe" };
    let mut report = report(
        &bundle,
        frames,
        &mut tally,
        &args.sky,
        light_source,
        args.truth_cells,
    );
    let declared = &tally.declared;
    // The synthetic camera and the truth renderer's images are direct light only: a bundle with
    // bounces is scored against a truth without them (its bounced light counts as error).
    report["bake_bounces"] = serde_json::json!(p.file.bake.bounces);
    report["truth_bounces"] = serde_json::json!(0);
    report["pruning"] = serde_json::Value::String(format!("{pruning:?}"));
    report["light"] = serde_json::Value::String(light);
    // The error bound the light model declared (pruning's dropped fraction, the cut's estimate).
    report["estimated_error_mean"] =
        serde_json::json!(declared.iter().sum::<f64>() / declared.len().max(1) as f64);
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    print_summary(&report, out);
    Ok(())
}

/// The synthetic world of `p` with what the pipeline and the flags add (its harmonic-image object,
/// the cut, the light from shadows, the sun), each said on standard error.
fn world<'a>(
    args: &DemoArgs,
    p: &'a Pipeline,
    bundle: &'a relight::bundle::Bundle,
    calib: &'a relight::calib::ProbeCalib,
) -> anyhow::Result<World<'a>> {
    let mut world = World::new(p, bundle, calib, args.truth_cells);
    world.harmonics = relight::assemble::object_harmonics(p, bundle)?;
    if p.file.bake.bounces > 0 {
        eprintln!(
            "note: the bundle has [bake] bounces = {}, but the synthetic camera and the truth \
             renderer's frames here are direct light only, so the scores below count its bounced \
             light as error; `relight bench bounces` scores bounces against a path-traced truth \
             with bounces",
            p.file.bake.bounces
        );
    }
    if let Some(h) = &world.harmonics {
        eprintln!(
            "object: relit from the band-{} harmonic images of {} (window {}); scored against the \
             truth renderer's {} object",
            h.band(),
            p.harmonics_path().unwrap_or_default().display(),
            p.file.object.window.name(),
            if p.scene.is_glossy() {
                "glossy"
            } else {
                "diffuse"
            }
        );
    }
    world.cut = relight::light::check_cut(bundle, p.file.run.cut)
        .map_err(|e| anyhow::anyhow!("{}: {e}", p.path.display()))?;
    if args.shadows {
        let light = relight::assemble::shadow_light(p, bundle, Default::default())?;
        eprintln!(
            "{}; the probe is not used",
            relight::assemble::describe_shadow_light(&light)
        );
        world.shadows = Some(light);
    }
    if world.sun.is_some() {
        eprintln!(
            "sun: the {} dominant small sources as disks of their own ({}'s [run] sun), traced \
             for each position",
            if args.shadows {
                "real shadows'"
            } else {
                "probe's"
            },
            p.path.display()
        );
    }
    Ok(world)
}

/// Every frame of the demo: composited, written (PNG, and EXR with `--exr`), the scored ones
/// against the truth; the contact sheet of the scored ones.
fn run_frames(
    args: &DemoArgs,
    p: &Pipeline,
    bundle: &relight::bundle::Bundle,
    world: &mut World<'_>,
    frames: usize,
) -> anyhow::Result<Tally> {
    let out = &args.out;
    let (w, h) = p.camera.size();
    // Cells of the finest level: the "full" blend uses every one of them.
    let n = relight::light::sampling_dome(bundle).len();
    let scored = scored_frames(&args.sky, args.scored, frames);
    let pruning: Pruning = p.file.run.pruning;
    let mut t = Tally::default();
    let mut white = None;
    let bar = progress::rows("frames", frames as u64);
    for f in 0..frames {
        let at = if frames > 1 {
            f as f64 / (frames - 1) as f64
        } else {
            0.0
        };
        let (env, segment) = sky_at(args, at, f)?;
        // One exposure for the whole run, from the first frame (a camera with fixed exposure).
        let white = match white {
            Some(w) => w,
            None => {
                let (_, first) = world.camera_linear(env.as_ref())?;
                *white.insert(1.1 * percentile_green(&first, 0.99).max(1e-6))
            }
        };
        let frame = world.frame(env.as_ref(), pruning, white, f as u64, scored.contains(&f))?;
        t.kept_counts.push(frame.pruning.kept.len() as f64);
        t.declared.push(frame.pruning.dropped_energy_fraction);
        t.blend_ms.push(frame.blend_ms);
        t.composite_ms.push(frame.composite_ms);
        write_png_bytes(
            &out.join(format!("frame_{f:04}.png")),
            w,
            h,
            &frame.composite,
        )?;
        if args.exr {
            let lin: Vec<[f32; 3]> = frame
                .composite
                .chunks_exact(3)
                .map(|c| [0, 1, 2].map(|k| srgb_to_linear(f32::from(c[k]) / 255.0) * white))
                .collect();
            write_exr_layers(
                &out.join(format!("frame_{f:04}.exr")),
                w,
                h,
                &[("composite", &lin)],
            )?;
        }
        if let Some(s) = frame.score {
            t.accuracy.push((segment.clone(), "full".into(), n, s.full));
            t.accuracy.push((
                segment.clone(),
                match (bundle.nested().is_some(), world.sun.is_some()) {
                    (true, false) => "cut",
                    (false, false) => "pruned",
                    (true, true) => "cut+sun",
                    (false, true) => "pruned+sun",
                }
                .into(),
                frame.pruning.kept.len(),
                s.pruned,
            ));
            t.sheet_rows.push([frame.camera, frame.composite, s.truth]);
        }
        bar.set_position(f as u64 + 1);
    }
    bar.finish_and_clear();
    if !t.sheet_rows.is_empty() {
        let (sw, sh, sheet) = contact_sheet(w, h, &t.sheet_rows);
        write_png_bytes(&out.join("sheet.png"), sw, sh, &sheet)?;
    }
    Ok(t)
}

fn print_summary(report: &serde_json::Value, out: &Path) {
    println!(
        "{} frames, {} sources, {:.0} blended on average (declared error {:.2} %); blend {:.1} ms, composite {:.1} ms (medians)",
        report["frames"],
        report["sources"],
        report["kept_mean"].as_f64().unwrap_or(0.0),
        100.0 * report["estimated_error_mean"].as_f64().unwrap_or(0.0),
        report["blend_ms_p50"].as_f64().unwrap_or(0.0),
        report["composite_ms_p50"].as_f64().unwrap_or(0.0)
    );
    if let Some(rows) = report["accuracy"].as_array() {
        for r in rows {
            println!(
                "  {:<9} {:<7} {:>5.0} frames: relative RMSE vs truth {:.2} %",
                r["segment"].as_str().unwrap_or(""),
                r["method"].as_str().unwrap_or(""),
                r["kept"].as_f64().unwrap_or(0.0),
                100.0 * r["rel_rmse_vs_truth"].as_f64().unwrap_or(0.0)
            );
        }
    }
    println!(
        "wrote {}/{{frame_*.png, sheet.png, report.json}}",
        out.display()
    );
}
