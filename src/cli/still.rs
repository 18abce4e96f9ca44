//! `relight still`: one photograph, its light solved from the shadows of the scene's real
//! occluders, the virtual object composited in.

use super::bake::cached_bundle;
use anyhow::Context;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::color::srgb_to_linear;
use relight::composite::Compositor;
use relight::config::Pipeline;
use relight::inverse::{ShadowLight, ShadowSettings, observe};
use std::path::Path;
use std::time::Instant;

/// Run `relight still`.
pub fn run(
    pipeline: &Path,
    photo: &Path,
    output: &Path,
    pixels: usize,
    measured_colour: bool,
) -> anyhow::Result<()> {
    let p = Pipeline::load(pipeline)?;
    if p.file.scene.proxy.is_empty() {
        anyhow::bail!(
            "{}: the scene has no [[scene.proxy]] (a real occluder), so the photo has no modelled \
             shadows to solve the light from (see pipelines/shadows.toml)",
            pipeline.display()
        );
    }
    let img = image::open(photo)
        .with_context(|| format!("reading the photo {}", photo.display()))?
        .to_rgb8();
    let (w, h) = p.camera.size();
    if img.dimensions() != (w, h) {
        anyhow::bail!(
            "{}: the photo is {}x{}, but the camera of {} is {w}x{h} (a photo from that camera, \
             uncropped and unscaled, is expected)",
            photo.display(),
            img.width(),
            img.height(),
            pipeline.display()
        );
    }
    let bundle = cached_bundle(&p, &p.cache_path())?;
    if bundle.nested().is_some() {
        anyhow::bail!(
            "{}: the light from shadows needs a flat bundle (remove [bake] fine_split)",
            pipeline.display()
        );
    }
    let t0 = Instant::now();
    let obs = observe(
        &p.camera,
        &p.scene,
        bundle.dome(),
        p.file.bake.strata,
        p.file.bake.seed,
        pixels,
    );
    eprintln!(
        "observation: {} pixels ({} in real shadows), {} of {} cells unobservable from them ({:.1} s)",
        obs.pixels.len(),
        obs.shadowed_count(),
        obs.unobservable().len(),
        bundle.dome().len(),
        t0.elapsed().as_secs_f64()
    );
    let mut light = ShadowLight::new(
        obs,
        bundle.dome(),
        ShadowSettings {
            max_pixels: pixels,
            ..Default::default()
        },
    );
    let bytes = img.into_raw();
    let linear: Vec<[f32; 3]> = bytes
        .chunks_exact(3)
        .map(|c| [0, 1, 2].map(|k| srgb_to_linear(f32::from(c[k]) / 255.0)))
        .collect();
    let est = light.estimate(&linear);
    if !est.observable {
        anyhow::bail!(
            "{}: the photo does not determine the light: of its {} observed pixels, {} / {} / {} \
             are usable (unclipped, finite) in red / green / blue, and each channel needs a tenth \
             of them, some in the real occluders' shadows; expose it darker (a clipped channel) or \
             check that the camera calibration matches the photo",
            photo.display(),
            light.observation().pixels.len(),
            est.usable[0],
            est.usable[1],
            est.usable[2]
        );
    }
    eprintln!(
        "light: lambda {:.2e} (GCV), {:.1} effective parameters, residual {:.2} %, {} pixels, {:.0} ms",
        est.lambda,
        est.effective_parameters,
        100.0 * est.residual,
        est.pixels,
        est.solve_ms
    );
    let all: Vec<u32> = (0..est.radiance.len() as u32).collect();
    let mut sums = BlendSums::default();
    blend_into(&bundle, &est.radiance, &all, &mut sums);
    let compositor = if measured_colour {
        let c = relight::inverse::colour::measure(light.observation(), &linear).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: --shadow-colour measured needs at least 16 lit and 16 partly shadowed ground \
                 pixels in the photo to measure the shift from; use --shadow-colour physical",
                photo.display()
            )
        })?;
        eprintln!(
            "shadow colour: gamma {:.3} / {:.3} / {:.3} (red / green / blue) from {} shadowed ground \
             pixels, rms log error {:.3}",
            c.gamma[0], c.gamma[1], c.gamma[2], c.pixels, c.rms_log_error
        );
        Compositor::with_shadow_colour(c.gamma)
    } else {
        Compositor::default()
    };
    let mut out = Vec::new();
    compositor.composite(&bundle, &sums, &bytes, w, h, &mut out)?;
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    relight::image_io::write_png_bytes(output, w, h, &out)?;
    eprintln!("wrote {}", output.display());
    Ok(())
}
