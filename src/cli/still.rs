//! `relight still`: one photograph, its light solved from the shadows of the scene's real
//! occluders, the virtual object composited in.

use super::bake::cached_bundle;
use anyhow::Context;
use relight::blend::{BlendSums, tiled::blend_into};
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

/// `relight still --probe`: the light from a probe image taken with the photo.
fn with_probe(
    p: &Pipeline,
    photo: &Path,
    output: &Path,
    probe: &Path,
    scale: f32,
) -> anyhow::Result<()> {
    use relight::probe::ProbeSampler;
    if !(scale.is_finite() && scale > 0.0) {
        anyhow::bail!(
            "--probe-scale {scale}: expected a positive factor (1 when the probe image and the photo were exposed alike)"
        );
    }
    let bytes = read_photo(p, photo, &p.path)?;
    let bundle = cached_bundle(p, &p.cache_path())?;
    let calib = relight::assemble::probe_calib(p)?;
    let sampler = ProbeSampler::new(&calib, relight::light::sampling_dome(&bundle));
    let image = read_probe_image(probe)?;
    let frame = image.view();
    let w = sampler
        .sample(&frame)
        .with_context(|| format!("sampling the probe image {}", probe.display()))?;
    let r: Vec<glam::Vec3> = w.radiance.iter().map(|v| *v * scale).collect();
    let energy = relight::prune::cell_energy(&bundle);
    let variation = relight::cut::fine_variation(&bundle);
    let cut = relight::light::check_cut(&bundle, p.file.run.cut)
        .map_err(|e| anyhow::anyhow!("{}: {e}", p.path.display()))?;
    let c = relight::light::choose(&bundle, &energy, &variation, p.file.run.pruning, cut, &r);
    eprintln!(
        "light: the probe image {} ({} cells, {} kept)",
        probe.display(),
        r.len(),
        c.report.kept.len()
    );
    let mut sums = BlendSums::default();
    blend_into(&bundle, &c.weights, &c.report.kept, &mut sums);
    let (cw, chh) = p.camera.size();
    let mut out = Vec::new();
    Compositor::default().composite(&bundle, &sums, &bytes, cw, chh, &mut out)?;
    write_output(output, cw, chh, &out)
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
}

pub fn run(a: &StillArgs<'_>) -> anyhow::Result<()> {
    let (pipeline, photo, output, pixels) = (a.pipeline, a.photo, a.output, a.pixels);
    let p = Pipeline::load(pipeline)?;
    if let Some((probe, scale)) = a.probe {
        return with_probe(&p, photo, output, probe, scale);
    }
    relight::assemble::check_shadow_scene(&p)?;
    let bytes = read_photo(&p, photo, pipeline)?;
    let (w, h) = p.camera.size();
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let t0 = Instant::now();
    let mut light = relight::assemble::shadow_light(
        &p,
        &bundle,
        ShadowSettings {
            max_pixels: pixels,
            ..Default::default()
        },
    )?;
    if let Some(f) = a.albedo {
        relight::assemble::apply_albedo_map(&mut light, (w, h), f)?;
    }
    eprintln!(
        "{} ({:.1} s)",
        relight::assemble::describe_shadow_light(&light),
        t0.elapsed().as_secs_f64()
    );
    let linear = relight::color::decode_srgb8(&bytes);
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
        "light: lambda {:.2e} (GCV), {:.1} effective parameters, condition number {:.3e}, residual \
         {:.2} %, {} pixels, {:.0} ms",
        est.lambda,
        est.effective_parameters,
        est.condition,
        100.0 * est.residual,
        est.pixels,
        est.solve_ms
    );
    let all: Vec<u32> = (0..est.radiance.len() as u32).collect();
    let mut sums = BlendSums::default();
    blend_into(&bundle, &est.radiance, &all, &mut sums);
    let compositor = if a.measured_colour {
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
    write_output(output, w, h, &out)
}
