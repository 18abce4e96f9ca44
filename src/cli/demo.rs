//! `relight demo`: the whole method on the embedded synthetic scene, frame by frame, measured against
//! the truth renderer.
//!
//! Per frame: the sky at that time → a linear (HDR) probe frame through the demo fisheye → 400 weights
//! → pruning → tiled blend → composite onto the camera frame (the scene without the object, rendered
//! by the truth renderer, exposed to 8-bit sRGB with sensor noise). On a few frames the truth
//! renderer also draws the scene *with* the object, and the composite is scored against it.
//!
//! Writes into `--out`: `demo.bundle` (cached while the scene is unchanged), `frame_NNNN.png`
//! (composites), `sheet.png` (camera | composite | truth, one row per scored frame), `report.json`.

use super::{bake::bake_to, inspect::describe, progress};
use anyhow::Context;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::bundle::Bundle;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::composite::Compositor;
use relight::config::Pipeline;
use relight::env::{Environment, LatLongEnv, MixedSky, open_environment};
use relight::image_io::{write_exr_layers, write_png_bytes};
use relight::probe::{ProbeFrame, ProbeSampler};
use relight::prune::{Pruning, cell_energy};
use relight::scene::srgb_to_linear;
use relight::synth::{Sensor, expose_to_srgb8, render_probe};
use relight::truth::{Quadrature, render_with, render_without_object};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The demo's default pruning: drop cells carrying at most 1 % of the blend's energy.
pub const DEFAULT_PRUNING: Pruning = Pruning::ErrorBudget { max_error: 0.01 };

/// Demo settings from the command line.
#[derive(Debug, Clone)]
pub struct DemoArgs {
    /// Output directory.
    pub out: PathBuf,
    /// Frames to run.
    pub frames: usize,
    /// `day` (the changing sky), a procedural sky name, or a lat-long `.exr`.
    pub sky: String,
    /// Degrees the sky turns per frame (for fixed skies and EXR files).
    pub rotate: f64,
    /// Frames scored against the truth renderer.
    pub scored: usize,
    /// Quadrature cells of the truth renderer.
    pub truth_cells: u32,
    /// Also write linear EXR frames.
    pub exr: bool,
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

/// Run the demo.
pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let p = Pipeline::demo()?;
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let bundle = cached_bundle(&p, &out.join("demo.bundle"))?;
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml"))?;
    let sampler = ProbeSampler::new(&calib, &p.dome);
    let energy = cell_energy(&bundle);
    let (w, h) = p.camera.size();
    let n = bundle.dome().len();
    let all: Vec<u32> = (0..n as u32).collect();
    let compositor = Compositor::default();
    let domain = p.dome.spec().domain;
    let frames = args.frames.max(1);
    let scored: Vec<usize> = if args.sky == "day" {
        // Two sunny frames (one under the passing cloud) and two overcast ones, then more evenly.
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
    };

    let mut sums = BlendSums::default();
    let mut composite = Vec::new();
    let (mut blend_ms, mut composite_ms, mut kept_counts) = (Vec::new(), Vec::new(), Vec::new());
    let mut accuracy: Vec<(String, String, usize, f64)> = Vec::new();
    let mut sheet_rows: Vec<[Vec<u8>; 3]> = Vec::new();
    let mut white = None;
    let bar = progress::rows("frames", frames as u64);
    for f in 0..frames {
        let t = if frames > 1 {
            f as f64 / (frames - 1) as f64
        } else {
            0.0
        };
        let (env, segment) = sky_at(args, t, f)?;
        let probe = render_probe(env.as_ref(), &calib, 2);
        let weights = sampler.sample(&ProbeFrame::Linear {
            width: calib.lens.width,
            height: calib.lens.height,
            data: &probe,
        })?;
        let r = &weights.radiance;
        let is_scored = scored.contains(&f);
        let q = Quadrature::new(env.as_ref(), domain, args.truth_cells)?;
        let camera_linear = render_without_object(&p.camera, &p.scene, &q);
        // One exposure for the whole run, from the first frame (as a camera with fixed exposure).
        let white = *white.get_or_insert_with(|| 1.1 * percentile(&camera_linear, 0.99).max(1e-6));
        let flat: Vec<f32> = camera_linear.iter().flatten().copied().collect();
        let camera = expose_to_srgb8(
            &flat,
            &Sensor {
                white,
                noise: 0.004,
                seed: f as u64,
            },
        );
        let pruned = DEFAULT_PRUNING.apply(r, &energy);
        kept_counts.push(pruned.kept.len() as f64);
        // Blend weights are in camera units: the probe's radiance scaled like the camera's exposure.
        let scale =
            |r: &[glam::Vec3]| -> Vec<glam::Vec3> { r.iter().map(|v| *v / white).collect() };
        let rw = scale(r);
        let truth = is_scored.then(|| render_with(&p.camera, &p.scene, &q, &|_| {}));
        for (method, kept) in [("full", &all), ("pruned", &pruned.kept)] {
            let t0 = Instant::now();
            blend_into(&bundle, &rw, kept, &mut sums);
            let t1 = Instant::now();
            compositor.composite(&bundle, &sums, &camera, w, h, &mut composite)?;
            let t2 = Instant::now();
            if method == "pruned" {
                blend_ms.push((t1 - t0).as_secs_f64() * 1e3);
                composite_ms.push((t2 - t1).as_secs_f64() * 1e3);
                write_png_bytes(
                    &out.join(format!("frame_{f:04}.png")),
                    w,
                    h,
                    composite.clone(),
                )?;
                if args.exr {
                    let lin: Vec<[f32; 3]> = composite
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
            }
            if let Some(truth) = &truth {
                let e = region_error(&bundle, &composite, &truth.with_object, white);
                accuracy.push((segment.clone(), method.to_string(), kept.len(), e));
                if method == "pruned" {
                    let tflat: Vec<f32> = truth.with_object.iter().flatten().copied().collect();
                    let t8 = expose_to_srgb8(
                        &tflat,
                        &Sensor {
                            white,
                            noise: 0.0,
                            seed: 0,
                        },
                    );
                    sheet_rows.push([camera.clone(), composite.clone(), t8]);
                }
            }
        }
        bar.set_position(f as u64 + 1);
    }
    bar.finish_and_clear();
    write_sheet(&out.join("sheet.png"), w, h, &sheet_rows)?;

    let report = report_json(
        &bundle,
        frames,
        &kept_counts,
        &mut blend_ms,
        &mut composite_ms,
        &accuracy,
        args,
    );
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    print_summary(&report, out);
    Ok(())
}

fn cached_bundle(p: &Pipeline, path: &Path) -> anyhow::Result<Bundle> {
    if let Some(b) = Bundle::open(path)
        .ok()
        .filter(|b| b.header().scene_hash == p.scene_hash())
    {
        eprintln!("using cached {}", path.display());
        return Ok(b);
    }
    let (frames, bytes) = bake_to(p, path)?;
    eprintln!(
        "baked {} cells in {:.1} s -> {} ({:.1} MB)",
        frames.cells,
        frames.seconds,
        path.display(),
        bytes as f64 / 1e6
    );
    let b = Bundle::open(path)?;
    std::fs::write(
        path.with_extension("inspect.json"),
        serde_json::to_string_pretty(&describe(&b))?,
    )?;
    Ok(b)
}

/// Relative RMSE over the region (object and influence pixels, all channels) of the 8-bit composite
/// against the truth radiance, both in the camera's linear units (`truth / white`, clipped to the
/// sensor's range like the camera would).
fn region_error(bundle: &Bundle, composite: &[u8], truth: &[[f32; 3]], white: f32) -> f64 {
    let region = bundle.region();
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for &p in region.object.pixels.iter().chain(&region.influence.pixels) {
        for c in 0..3 {
            let a = f64::from(srgb_to_linear(
                f32::from(composite[3 * p as usize + c]) / 255.0,
            ));
            let b = f64::from((truth[p as usize][c] / white).clamp(0.0, 1.0));
            num += (a - b).powi(2);
            den += b * b;
        }
    }
    (num / den.max(1e-30)).sqrt()
}

fn percentile(px: &[[f32; 3]], q: f64) -> f32 {
    let mut g: Vec<f32> = px.iter().map(|p| p[1]).filter(|v| *v > 0.0).collect();
    if g.is_empty() {
        return 1.0;
    }
    g.sort_by(f32::total_cmp);
    g[((g.len() - 1) as f64 * q) as usize]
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
    write_png_bytes(path, (3 * w) as u32, (h * rows.len()) as u32, sheet)?;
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
        for method in ["full", "pruned"] {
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
        "sources": bundle.dome().len(),
        "sky": args.sky,
        "pruning": format!("{DEFAULT_PRUNING:?}"),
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
        "{} frames, {} sources, kept {:.0} on average; blend {:.1} ms, composite {:.1} ms (medians)",
        report["frames"],
        report["sources"],
        report["kept_mean"].as_f64().unwrap_or(0.0),
        report["blend_ms_p50"].as_f64().unwrap_or(0.0),
        report["composite_ms_p50"].as_f64().unwrap_or(0.0)
    );
    if let Some(rows) = report["accuracy"].as_array() {
        for r in rows {
            println!(
                "  {:<9} {:<7} {:>5.0} cells: relative RMSE vs truth {:.2} %",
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
