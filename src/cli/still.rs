//! `relight still`: one photograph, its light solved from the shadows of the scene's real
//! occluders, the virtual object composited in.

use super::bake::cached_bundle;
use anyhow::Context;
use relight::assemble::StillLight;
use relight::composite::Compositor;
use relight::config::Pipeline;
use relight::inverse::ShadowSettings;
use std::path::Path;
use std::time::Instant;

/// The photo as 8-bit sRGB bytes of the pipeline camera's size (also `relight albedo`'s frames).
pub(super) fn read_photo(p: &Pipeline, photo: &Path, pipeline: &Path) -> anyhow::Result<Vec<u8>> {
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
    Ok(img.into_raw())
}

/// A probe image: a linear `.exr` (its `chromaticities` honoured) or an 8-bit sRGB PNG/JPEG.
pub(super) fn read_probe_image(probe: &Path) -> anyhow::Result<relight::stream::ProbeImage> {
    use relight::stream::{ProbeData, ProbeImage};
    let is_exr = probe
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    let (width, height, data) = if is_exr {
        let (w, h, px) = relight::image_io::read_exr_rgb(probe)
            .map_err(|why| anyhow::anyhow!("reading the probe image {}: {why}", probe.display()))?;
        (
            w as u32,
            h as u32,
            ProbeData::Linear(px.into_iter().flatten().collect()),
        )
    } else {
        let img = image::open(probe)
            .with_context(|| format!("reading the probe image {}", probe.display()))?
            .to_rgb8();
        let (w, h) = img.dimensions();
        (w, h, ProbeData::Srgb8(img.into_raw()))
    };
    Ok(ProbeImage {
        width,
        height,
        data,
        ..ProbeImage::new(0, 0)
    })
}

/// The photo's gain against the probe image's light, read on the scene the object leaves
/// unshadowed (as `relight run` measures it): said, and warned about when it is further from 1
/// than the calibration allows ([`relight::composite::exposure::GAIN_DRIFT`]).
fn probe_gain(
    bundle: &relight::bundle::Bundle,
    l: &relight::pipeline::Lighting,
    bytes: &[u8],
    photo: &Path,
) {
    use relight::composite::exposure::{
        ExposureTracker, GAIN_DRIFT, influence_pixels, reference_pixels,
    };
    let plan = relight::composite::CompositePlan::new(bundle);
    let reference = reference_pixels(&plan, bundle, &l.sums, &influence_pixels(&plan));
    let mut tracker = ExposureTracker::measuring(&plan);
    tracker.set_reference(&reference, 1);
    if !tracker.measure(bytes) {
        return;
    }
    let g = tracker.gain();
    eprintln!(
        "camera gain against the probe's light: [{:.3}, {:.3}, {:.3}] (1: as calibrated)",
        g[0], g[1], g[2]
    );
    if g.iter().any(|v| (v - 1.0).abs() > GAIN_DRIFT) {
        eprintln!(
            "warning: {}: the photo reads [{:.3}, {:.3}, {:.3}] times the probe image's light on \
             the scene the object leaves unshadowed (more than {:.0} % from 1): --probe-scale \
             (the ratio of their exposures) is off, the photo's white balance differs, or the \
             probe clips the sun; the object is composited at the probe's light",
            photo.display(),
            g[0],
            g[1],
            g[2],
            100.0 * GAIN_DRIFT
        );
    }
}

fn write_output(output: &Path, w: u32, h: u32, out: &[u8]) -> anyhow::Result<()> {
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    relight::image_io::write_png_bytes(output, w, h, out)?;
    eprintln!("wrote {}", output.display());
    Ok(())
}

/// Run `relight still`.
/// What `relight still` was asked.
pub struct StillArgs<'a> {
    /// The pipeline file.
    pub pipeline: &'a Path,
    /// The photograph.
    pub photo: &'a Path,
    /// Output PNG.
    pub output: &'a Path,
    /// Pixels the light is solved from.
    pub pixels: usize,
    /// The photo's own shadow colour for the inserted shadows.
    pub measured_colour: bool,
    /// A probe image taken with the photo (instead of the light from shadows), and the factor from
    /// its linear values to the photo's.
    pub probe: Option<(&'a Path, f32)>,
    /// An albedo map in place of the scene model's (or the pipeline's).
    pub albedo: Option<&'a Path>,
    /// Composite a photo that does not fit the modelled scene anyway.
    pub force: bool,
}

pub fn run(a: &StillArgs<'_>) -> anyhow::Result<()> {
    let (pipeline, photo, output) = (a.pipeline, a.photo, a.output);
    let p = Pipeline::load(pipeline)?;
    super::check::output_file("-o", output)?;
    match a.albedo {
        Some(f) => super::check::albedo_map(f, p.camera.size())?,
        None if a.probe.is_none() => super::check::pipeline_inputs(&p)?,
        None => {}
    }
    let light = match a.probe {
        Some((probe, scale)) => {
            if !(scale.is_finite() && scale > 0.0) {
                anyhow::bail!(
                    "--probe-scale {scale}: expected a positive factor (1 when the probe image and \
                     the photo were exposed alike)"
                );
            }
            StillLight::Probe {
                image: read_probe_image(probe)?,
                scale,
            }
        }
        None => {
            relight::assemble::check_shadow_scene(&p)?;
            StillLight::Shadows {
                settings: ShadowSettings {
                    max_pixels: a.pixels,
                    ..p.file.run.light.shadow_settings().unwrap_or_default()
                },
                albedo: a.albedo,
            }
        }
    };
    let from_probe = a.probe.is_some();
    let bytes = read_photo(&p, photo, pipeline)?;
    let (w, h) = p.camera.size();
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let t0 = Instant::now();
    let lit =
        relight::assemble::light_still(&p, &bundle, &bytes, light, &|line| eprintln!("{line}"))
            .map_err(|e| match a.probe {
                Some((probe, _)) => anyhow::anyhow!("{}: {e}", probe.display()),
                None => anyhow::anyhow!(e),
            })?;
    let l = &lit.lighting;
    if let Some(est) = &l.shadow {
        if !est.observable {
            anyhow::bail!(
                "{}: the photo does not determine the light: of its {} observed pixels, {} / {} / {} \
                 are usable (unclipped, finite) in red / green / blue, and each channel needs a \
                 fiftieth of them, some in the real occluders' shadows; expose it darker (a clipped \
                 channel) or check that the camera calibration matches the photo",
                photo.display(),
                lit.observation.as_ref().map_or(0, |o| o.pixels.len()),
                est.usable[0],
                est.usable[1],
                est.usable[2]
            );
        }
        eprintln!(
            "light: lambda {:.2e}, {:.1} effective parameters, condition number {:.3e}, residual \
             {:.2} %, {} pixels, {} sun(s) from the shadows ({} tried), {:.0} ms",
            est.lambda,
            est.effective_parameters,
            est.condition,
            100.0 * est.residual,
            est.pixels,
            l.suns,
            est.sun_evaluations,
            t0.elapsed().as_secs_f64() * 1e3
        );
    } else if from_probe {
        eprintln!(
            "light: the probe image ({} sources kept, {} as disks of their own)",
            l.kept, l.suns
        );
        probe_gain(&bundle, l, &bytes, photo);
    }
    if let Some(fit) = &l.fit
        && !fit.fits()
    {
        if a.force {
            eprintln!(
                "warning: {}: {}; composited anyway (--force)",
                photo.display(),
                fit.explain()
            );
        } else {
            anyhow::bail!(
                "{}: {}. Nothing was written; --force composites it anyway",
                photo.display(),
                fit.explain()
            );
        }
    }
    let compositor = if a.measured_colour {
        let obs = lit.observation.as_ref().ok_or_else(|| {
            anyhow::anyhow!(
                "--shadow-colour measured is measured on the photo's real shadows: not with --probe"
            )
        })?;
        let linear = relight::color::decode_srgb8(&bytes);
        let c = relight::inverse::colour::measure(obs, &linear).ok_or_else(|| {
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
    compositor.composite(&bundle, &l.sums, &bytes, w, h, &mut out)?;
    write_output(output, w, h, &out)
}
