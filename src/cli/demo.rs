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
use relight::bundle::Bundle;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::color::srgb_to_linear;
use relight::config::Pipeline;
use relight::env::{Environment, LatLongEnv, MixedSky, open_environment};
use relight::eval::world::{World, percentile_green};
use relight::image_io::{write_exr_layers, write_png_bytes};
use relight::prune::Pruning;
use serde_json::json;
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
    let seg = if args.sky.starts_with("overcast") {
        "overcast"
    } else {
        "sunny"
    };
    if angle != 0.0 {
        anyhow::bail!(
            "--rotate works with lat-long .exr skies; procedural skies take an azimuth in their name"
        );
    }
    Ok((open_environment(&args.sky)?, seg.into()))
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// What the demo measured over its frames.
#[derive(Default)]
struct Tally {
    blend_ms: Vec<f64>,
    composite_ms: Vec<f64>,
    kept_counts: Vec<f64>,
    declared: Vec<f64>,
    /// (segment, method, frames, relative RMSE).
    accuracy: Vec<(String, String, usize, f64)>,
    /// camera | composite | truth of each scored frame.
    sheet_rows: Vec<[Vec<u8>; 3]>,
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
        if args.shadows {
            anyhow::bail!(
                "--sun takes the sun out of the probe's light; with --light shadows there is no probe"
            );
        }
        p.file.run.sun.get_or_insert_with(Default::default);
    }
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml"))?;
    let frames = args.frames.max(1);
    // The file's `[run] pruning` (an error budget of 1 % when it says nothing), as `relight run`.
    let pruning: Pruning = p.file.run.pruning;
    let mut world = world(args, &p, &bundle, &calib)?;
    let tally = run_frames(args, &p, &bundle, &mut world, frames)?;
    let light = match bundle.nested() {
        Some(nd) => format!(
            "cut of {} coarse + {} fine cells, {:?}",
            nd.coarse().len(),
            nd.fine().len(),
            world.cut
        ),
        None => format!("{} cells, pruned by {pruning:?}", bundle.sources()),
    };
    let Tally {
        mut blend_ms,
        mut composite_ms,
        kept_counts,
        declared,
        accuracy,
        ..
    } = tally;
    let mut report = report_json(
        &bundle,
        frames,
        &kept_counts,
        &mut blend_ms,
        &mut composite_ms,
        &accuracy,
        args,
    );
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

/// The frames scored against the truth renderer: on the day two sunny frames (one under the
/// passing cloud) and two overcast ones, then more evenly; else evenly.
fn scored_frames(args: &DemoArgs, frames: usize) -> Vec<usize> {
    if args.sky == "day" {
        let mut s: Vec<usize> = [0.1, 0.3, 0.8, 0.95]
            .iter()
            .map(|t| ((t * (frames - 1) as f64).round() as usize).min(frames - 1))
            .collect();
        s.truncate(args.scored);
        s.dedup();
        s
    } else {
        (0..args.scored.min(frames))
            .map(|k| k * frames / args.scored.max(1))
            .collect()
    }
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
            "sun: the probe's dominant small sources as disks of their own ({}'s [run] sun), traced \
             for each position",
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
    let scored = scored_frames(args, frames);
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
    write_sheet(&out.join("sheet.png"), w, h, &t.sheet_rows)?;
    Ok(t)
}

fn write_sheet(path: &Path, w: u32, h: u32, rows: &[[Vec<u8>; 3]]) -> anyhow::Result<()> {
    if rows.is_empty() {
        return Ok(());
    }
    let (w, h) = (w as usize, h as usize);
    let mut sheet = vec![0u8; 3 * 3 * w * h * rows.len()];
    for (r, row) in rows.iter().enumerate() {
        for (c, img) in row.iter().enumerate() {
            for y in 0..h {
                let src = &img[3 * y * w..3 * (y + 1) * w];
                let o = 3 * ((r * h + y) * 3 * w + c * w);
                sheet[o..o + 3 * w].copy_from_slice(src);
            }
        }
    }
    write_png_bytes(path, (3 * w) as u32, (h * rows.len()) as u32, &sheet)?;
    Ok(())
}

fn report_json(
    bundle: &Bundle,
    frames: usize,
    kept: &[f64],
    blend_ms: &mut [f64],
    composite_ms: &mut [f64],
    accuracy: &[(String, String, usize, f64)],
    args: &DemoArgs,
) -> serde_json::Value {
    // Mean error per (segment, method) over the scored frames.
    let mut rows = Vec::new();
    for segment in ["sunny", "overcast"] {
        for method in ["full", "pruned", "cut", "pruned+sun", "cut+sun"] {
            let hits: Vec<&(String, String, usize, f64)> = accuracy
                .iter()
                .filter(|a| a.0 == segment && a.1 == method)
                .collect();
            if hits.is_empty() {
                continue;
            }
            let e = hits.iter().map(|a| a.3).sum::<f64>() / hits.len() as f64;
            let k = hits.iter().map(|a| a.2 as f64).sum::<f64>() / hits.len() as f64;
            rows.push(json!({
                "segment": segment,
                "method": method,
                "kept": k,
                "rel_rmse_vs_truth": e,
                "scored_frames": hits.len(),
            }));
        }
    }
    json!({
        "frames": frames,
        "sources": bundle.sources(),
        "sky": args.sky,
        "light_source": if args.shadows { "shadows" } else { "probe" },
        "kept_mean": kept.iter().sum::<f64>() / kept.len().max(1) as f64,
        "blend_ms_p50": median(blend_ms),
        "composite_ms_p50": median(composite_ms),
        "truth_cells": args.truth_cells,
        "accuracy": rows,
        "bundle_bytes": bundle.bytes(),
        "threads": rayon::current_num_threads(),
    })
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
