//! `relight demo`: bake the embedded demo scene (cached by scene hash) and show what it holds.
//!
//! Writes into the output directory: `demo.bundle`, `inspect.json`, `region.png` (object pixels white,
//! influence region orange, the rest dimmed), `relit.png` (`Σ r_i O_i` over the region under the sky's
//! cell means, the camera frame elsewhere), `truth.png` (the truth renderer under the same sky), and
//! `sheet.png` (region | relit | truth).

use super::{bake::bake_to, inspect::describe, progress};
use anyhow::Context;
use relight::blend::reference::blend;
use relight::bundle::Bundle;
use relight::config::Pipeline;
use relight::env::open_environment;
use relight::image_io::{write_png, write_png_bytes};
use relight::scene::linear_to_srgb;
use relight::truth::{DEFAULT_QUADRATURE_CELLS, render_truth};
use std::path::Path;

/// Quadrature cells for the demo's truth preview: a quarter of the default, for speed.
const PREVIEW_TRUTH_CELLS: u32 = DEFAULT_QUADRATURE_CELLS / 4;

/// Run the demo into `out` under `sky`.
pub fn run(out: &Path, sky: &str) -> anyhow::Result<()> {
    let p = Pipeline::demo()?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("demo.bundle");
    let cached = Bundle::open(&path)
        .ok()
        .filter(|b| b.header().scene_hash == p.scene_hash());
    let bundle = match cached {
        Some(b) => {
            eprintln!("using cached {}", path.display());
            b
        }
        None => {
            let (frames, bytes) = bake_to(&p, &path)?;
            eprintln!(
                "baked {} cells in {:.1} s -> {} ({:.1} MB)",
                frames.cells,
                frames.seconds,
                path.display(),
                bytes as f64 / 1e6
            );
            Bundle::open(&path)?
        }
    };
    let info = describe(&bundle);
    std::fs::write(
        out.join("inspect.json"),
        serde_json::to_string_pretty(&info)?,
    )?;
    println!("{}", serde_json::to_string_pretty(&info)?);

    let env = open_environment(sky)?;
    let (w, h) = p.camera.size();
    let bar = progress::rows("truth", u64::from(h));
    let truth = render_truth(
        &p.camera,
        &p.scene,
        env.as_ref(),
        p.dome.spec().domain,
        PREVIEW_TRUTH_CELLS,
        &|n| bar.set_position(n),
    )?;
    bar.finish_and_clear();

    // Weights: the sky's mean radiance over each dome cell, as a perfect probe would measure.
    let weights: Vec<glam::Vec3> = env
        .cell_means(p.dome.partition())
        .iter()
        .map(|m| m.as_vec3())
        .collect();
    let blended = blend(&bundle, &weights);
    let mut relit = truth.without_object.clone();
    let region = bundle.region();
    for (k, &px) in region.object.pixels.iter().enumerate() {
        relit[px as usize] = blended.object[k];
    }
    for (k, &px) in region.influence.pixels.iter().enumerate() {
        relit[px as usize] = blended.influence_with[k];
    }
    let exposure = 0.75 / percentile_luma(&truth.without_object, 0.99).max(1e-6);
    let region: Vec<u8> = bundle
        .class_map()
        .iter()
        .zip(&truth.with_object)
        .flat_map(|(&c, t)| {
            let g = (linear_to_srgb(t[1] * exposure) * 255.0) as u8;
            match c {
                2 => [255, 255, 255],
                1 => [255, 140u8.saturating_add(g / 4), 40],
                _ => [g / 3, g / 3, g / 3],
            }
        })
        .collect();
    write_png_bytes(&out.join("region.png"), w, h, region.clone())?;
    write_png(&out.join("relit.png"), w, h, &relit, exposure)?;
    write_png(&out.join("truth.png"), w, h, &truth.with_object, exposure)?;
    let mut sheet = vec![0u8; (3 * w * h * 3) as usize];
    let encode = |v: &[f32; 3]| v.map(|c| (linear_to_srgb(c * exposure) * 255.0 + 0.5) as u8);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let i = y * w as usize + x;
            let row = y * 3 * w as usize;
            let put = |sheet: &mut Vec<u8>, col: usize, rgb: [u8; 3]| {
                let o = (row + col * w as usize + x) * 3;
                sheet[o..o + 3].copy_from_slice(&rgb);
            };
            put(
                &mut sheet,
                0,
                [region[3 * i], region[3 * i + 1], region[3 * i + 2]],
            );
            put(&mut sheet, 1, encode(&relit[i]));
            put(&mut sheet, 2, encode(&truth.with_object[i]));
        }
    }
    write_png_bytes(&out.join("sheet.png"), 3 * w, h, sheet)?;
    eprintln!("wrote {}/{{region,relit,truth,sheet}}.png", out.display());
    Ok(())
}

/// The `q` quantile of the green channel (for exposure).
fn percentile_luma(px: &[[f32; 3]], q: f64) -> f32 {
    let mut g: Vec<f32> = px.iter().map(|p| p[1]).filter(|v| *v > 0.0).collect();
    if g.is_empty() {
        return 1.0;
    }
    g.sort_by(f32::total_cmp);
    g[((g.len() - 1) as f64 * q) as usize]
}
