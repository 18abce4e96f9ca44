//! `relight albedo`: a textured shadow surface's albedo per pixel, fitted from a clip of the
//! camera under changing light (paper §3.2, unknown reflectance), written as an EXR that
//! `[run] light = { kind = "shadows", albedo = "…" }` and `relight still --albedo` read.

use super::bake::cached_bundle;
use super::still::read_photo;
use anyhow::Context;
use glam::Vec3;
use relight::config::Pipeline;
use relight::inverse::ShadowSettings;
use relight::inverse::albedo::{albedo_map, fit_albedo_with};
use std::path::{Path, PathBuf};

/// What `relight albedo` is asked.
pub struct AlbedoArgs<'a> {
    pub pipeline: &'a Path,
    /// Frames (PNG or JPEG, sRGB) or directories of them.
    pub frames: &'a [PathBuf],
    pub output: &'a Path,
    pub rounds: usize,
    /// The mean albedo over the fitted ground pixels (absent: the scene model's mean there).
    pub mean: Option<f32>,
}

/// The frames named: files as given, directories' PNG and JPEG files in name order.
fn frame_files(frames: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for f in frames {
        if f.is_dir() {
            let mut in_dir: Vec<PathBuf> = std::fs::read_dir(f)
                .with_context(|| format!("listing {}", f.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        ["png", "jpg", "jpeg"].contains(&e.to_ascii_lowercase().as_str())
                    })
                })
                .collect();
            in_dir.sort();
            if in_dir.is_empty() {
                anyhow::bail!("{}: no PNG or JPEG frames in this directory", f.display());
            }
            out.extend(in_dir);
        } else {
            out.push(f.clone());
        }
    }
    if out.len() < 2 {
        anyhow::bail!(
            "{} frame(s) given: the albedo is separated from the light by shadows that move, so at \
             least 2 frames under different light are needed (5 s of a moving sun, or a lamp moved)",
            out.len()
        );
    }
    Ok(out)
}

pub fn run(a: &AlbedoArgs<'_>) -> anyhow::Result<()> {
    let p = Pipeline::load(a.pipeline)?;
    super::check::output_file("-o", a.output)?;
    if let Some(m) = a.mean
        && !(m > 0.0 && m <= relight::inverse::albedo::MAX_ALBEDO)
    {
        anyhow::bail!(
            "--mean {m}: expected an albedo in (0, {}] (a grey card's is 0.18)",
            relight::inverse::albedo::MAX_ALBEDO
        );
    }
    if a.rounds == 0 {
        anyhow::bail!("--rounds 0: expected at least 1 alternation");
    }
    relight::assemble::check_shadow_scene(&p)?;
    let files = frame_files(a.frames)?;
    let (w, h) = p.camera.size();
    let mut frames = Vec::with_capacity(files.len());
    for f in &files {
        frames.push(relight::color::decode_srgb8(&read_photo(
            &p, f, a.pipeline,
        )?));
    }
    let bundle = cached_bundle(&p, &p.cache_path())?;
    // Every candidate pixel, so that a run's pixels (any max-pixels) are among the fitted ones.
    let settings = ShadowSettings {
        max_pixels: relight::inverse::observe::CANDIDATES as usize,
        ..Default::default()
    };
    let mut light = relight::assemble::shadow_light(&p, &bundle, settings)?;
    eprintln!("{}", relight::assemble::describe_shadow_light(&light));
    let obs = light.observation().clone();
    let m = obs.pixels.len();
    let mean = match a.mean {
        Some(v) => Vec3::splat(v),
        None => obs.scale_albedo(),
    };
    let bar = super::progress::count("fitting the albedo", a.rounds as u64, "rounds");
    // With `[run] sun` each frame's sun is found in its shadows (as `relight still` and a run
    // find it) and solved as a disk of its own beside the cells.
    let suns = p
        .file
        .run
        .sun
        .map(|sun| relight::inverse::albedo::AlbedoSuns {
            camera: &p.camera,
            scene: &p.scene,
            search: relight::inverse::SunSearch::new(sun.max_sources, sun.side),
        });
    let fit = fit_albedo_with(&mut light, &frames, mean, a.rounds, suns, |r| {
        bar.set_position(r as u64)
    });
    bar.finish_and_clear();
    if fit.frames_used < 2 {
        anyhow::bail!(
            "only {} of the {} frames determined their light (too dark, clipped, or no real \
             shadow in view): the albedo cannot be separated from the light",
            fit.frames_used,
            frames.len()
        );
    }
    let map = albedo_map(&fit, &obs, mean);
    relight::image_io::write_exr_layers(a.output, w, h, &[("albedo", &map)])?;
    eprintln!(
        "albedo of {m} pixels from {} of {} frames, {} rounds (last change {:.2} %), mean {:.3} / \
         {:.3} / {:.3}; the other pixels hold the mean; wrote {}",
        fit.frames_used,
        frames.len(),
        a.rounds,
        100.0 * fit.last_change,
        mean.x,
        mean.y,
        mean.z,
        a.output.display()
    );
    Ok(())
}
