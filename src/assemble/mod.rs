//! Assembling a run from its pipeline file: the probe calibration, the camera and probe sources,
//! and the sink that `[run]` names, each checked against the calibrations. What `relight run` and
//! `relight record` start from, in the library so that tests and benches build runs the same way.
//! It sits above both the runtime (`pipeline`, `io`) and the evaluation harness (the synthetic
//! day's sources come from [`crate::eval::synthetic`]).

use crate::bounds::OutOfBounds;
use crate::calib::{CalibError, DEMO_PROBE, ProbeCalib, load_probe, parse_probe};
use crate::config::Pipeline;
use crate::dome::DomeError;
use crate::eval::synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe};
use crate::io::{
    ImagesCamera, ImagesProbe, VideoCamera, VideoProbe, VideoSink, open_v4l2, open_v4l2_output,
    open_v4l2_probe,
};
use crate::pipeline::{
    CameraSource, CameraSpec, ExrSink, NullSink, PngSink, ProbeSource, ProbeSpec, RawStdoutSink,
    ReplayCamera, ReplayProbe, Sink, SinkSpec, SourceError,
};
mod method;
mod still;

pub use method::RunParts;
pub use still::{StillLight, StillLit, light_still};

use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Errors assembling a run.
#[derive(Debug, thiserror::Error)]
pub enum AssembleError {
    /// The probe calibration cannot be used.
    #[error(transparent)]
    Calib(#[from] CalibError),
    /// A source or sink cannot be opened.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A frame rate out of bounds.
    #[error(transparent)]
    Bound(#[from] OutOfBounds),
    /// The synthetic day cannot be rendered.
    #[error(transparent)]
    Dome(#[from] DomeError),
    /// A source's frames do not fit its calibration.
    #[error("{0}")]
    Mismatch(String),
    /// The GPU path cannot start.
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    /// The harmonic-image object cannot be read.
    #[error(transparent)]
    Harmonics(#[from] crate::harmonics::HarmonicsError),
}

/// The probe calibration of `p`'s `[run] probe_calib`, or the demo probe's.
///
/// # Errors
/// [`CalibError`] naming the file.
pub fn probe_calib(p: &Pipeline) -> Result<ProbeCalib, CalibError> {
    match &p.file.run.probe_calib {
        Some(f) => load_probe(&relative(p, f)),
        None => parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")),
    }
}

/// The pipeline's `[object] harmonics` for `bundle` (its object pixels, its dome), through
/// `[object] window`; `None` without one.
///
/// # Errors
/// [`crate::harmonics::HarmonicsError`] naming the file.
pub fn object_harmonics(
    p: &Pipeline,
    bundle: &crate::bundle::Bundle,
) -> Result<Option<crate::harmonics::ObjectHarmonics>, crate::harmonics::HarmonicsError> {
    p.harmonics_path()
        .map(|path| {
            crate::harmonics::ObjectHarmonics::load(
                &path,
                crate::light::sampling_dome(bundle),
                &bundle.region().object.pixels,
                p.camera.size(),
            )
            .map(|h| h.with_window(p.file.object.window))
        })
        .transpose()
}

/// A run's camera and probe sources.
pub type Sources = (Box<dyn CameraSource>, Box<dyn ProbeSource>);

/// `f` relative to the pipeline file.
fn relative(p: &Pipeline, f: &Path) -> PathBuf {
    p.path.parent().unwrap_or(Path::new(".")).join(f)
}

/// The camera and probe sources of `p`'s `[run]`, checked against the camera's and the probe's
/// calibrations (a synthetic day is rendered first if either is synthetic; `progress` is told).
///
/// # Errors
/// [`AssembleError`] naming the file or device at fault.
pub fn sources(
    p: &Pipeline,
    calib: &ProbeCalib,
    progress: &dyn Fn(&str),
) -> Result<Sources, AssembleError> {
    let mut day = Day {
        p,
        calib,
        progress,
        day: None,
    };
    let camera = camera_source(p, &mut day)?;
    let probe = probe_source(p, calib, &mut day)?;
    check_sizes(p, calib, camera.as_ref(), probe.as_ref())?;
    Ok((camera, probe))
}

/// The synthetic day, rendered on first use and shared by a synthetic camera and probe.
struct Day<'a> {
    p: &'a Pipeline,
    calib: &'a ProbeCalib,
    progress: &'a dyn Fn(&str),
    day: Option<Arc<SyntheticDay>>,
}

impl Day<'_> {
    fn get(&mut self) -> Result<Arc<SyntheticDay>, DomeError> {
        if let Some(d) = &self.day {
            return Ok(d.clone());
        }
        let keys = self.p.file.run.day_keyframes;
        (self.progress)(&match &self.p.room {
            Some(r) => format!(
                "rendering the room's light ({} patches, {} lamps) for {keys} keyframes \
                 of the synthetic day ...",
                r.patches.len(),
                r.lamps(crate::near::LAMP_FACTOR).len()
            ),
            None => format!("rendering {keys} keyframes of the synthetic day ..."),
        });
        let p = self.p;
        let d = Arc::new(match (&p.room, &p.file.near) {
            (Some(room), Some(near)) => SyntheticDay::room(
                (&p.camera, &p.scene),
                p.dome.spec().domain,
                (room, near.probe_at()),
                self.calib,
                keys,
                p.file.run.day_period_s,
            )?,
            _ => SyntheticDay::new(
                &p.camera,
                &p.scene,
                p.dome.spec().domain,
                self.calib,
                keys,
                p.file.run.day_period_s,
            )?,
        });
        self.day = Some(d.clone());
        Ok(d)
    }
}

/// The camera source `[run.camera]` names.
fn camera_source(p: &Pipeline, day: &mut Day<'_>) -> Result<Box<dyn CameraSource>, AssembleError> {
    Ok(match &p.file.run.camera {
        CameraSpec::Synthetic { fps, noise } => {
            Box::new(SyntheticCamera::new(day.get()?, *fps)?.with_noise(frame_noise(*noise)))
        }
        CameraSpec::Replay { path, pace, looped } => {
            Box::new(ReplayCamera::open(&relative(p, path), *pace, *looped)?)
        }
        CameraSpec::Video { path, pace, looped } => {
            Box::new(VideoCamera::open(&relative(p, path), *pace, *looped)?)
        }
        CameraSpec::Images {
            path,
            fps,
            timestamps,
            pace,
            looped,
        } => Box::new(ImagesCamera::open(
            &relative(p, path),
            *fps,
            timestamps.as_ref().map(|t| relative(p, t)).as_deref(),
            *pace,
            *looped,
        )?),
        CameraSpec::V4l2 {
            device,
            format,
            width,
            height,
            fps,
        } => open_v4l2(device, *format, *width, *height, *fps)?,
    })
}

/// The probe source `[run.probe]` names (its brackets merged, where it has them).
fn probe_source(
    p: &Pipeline,
    calib: &ProbeCalib,
    day: &mut Day<'_>,
) -> Result<Box<dyn ProbeSource>, AssembleError> {
    Ok(match &p.file.run.probe {
        ProbeSpec::Synthetic { fps, noise } => {
            Box::new(SyntheticProbe::new(day.get()?, *fps)?.with_noise(frame_noise(*noise)))
        }
        ProbeSpec::Replay { path, pace, looped } => {
            Box::new(ReplayProbe::open(&relative(p, path), *pace, *looped)?)
        }
        ProbeSpec::Video {
            path,
            pace,
            looped,
            exposures,
        } => bracketed(
            Box::new(VideoProbe::open(&relative(p, path), *pace, *looped)?),
            exposures,
            calib,
            p,
        )?,
        ProbeSpec::Images {
            path,
            fps,
            timestamps,
            pace,
            looped,
            exposures,
        } => bracketed(
            Box::new(ImagesProbe::open(
                &relative(p, path),
                *fps,
                timestamps.as_ref().map(|t| relative(p, t)).as_deref(),
                *pace,
                *looped,
            )?),
            exposures,
            calib,
            p,
        )?,
        ProbeSpec::V4l2 {
            device,
            format,
            width,
            height,
            fps,
            exposure_100us,
            exposures,
            settle_frames,
        } => v4l2_probe(
            p,
            calib,
            V4l2Probe {
                device,
                format: *format,
                size: (*width, *height),
                fps: *fps,
                exposure_100us: *exposure_100us,
                exposures,
                settle_frames: *settle_frames,
            },
        )?,
    })
}

/// A `[run.probe] kind = "v4l2"` section.
struct V4l2Probe<'a> {
    device: &'a str,
    format: crate::io::PixelFormat,
    size: (u32, u32),
    fps: f64,
    exposure_100us: Option<i64>,
    exposures: &'a [f64],
    settle_frames: u32,
}

/// A V4L2 probe at a fixed exposure, or cycling a bracket merged through the probe's response.
fn v4l2_probe(
    p: &Pipeline,
    calib: &ProbeCalib,
    w: V4l2Probe<'_>,
) -> Result<Box<dyn ProbeSource>, AssembleError> {
    if w.exposures.is_empty() {
        open_v4l2_probe(
            w.device,
            w.format,
            w.size.0,
            w.size.1,
            w.fps,
            w.exposure_100us,
        )
        .map_err(AssembleError::from)
    } else {
        if w.exposure_100us.is_some() {
            return Err(AssembleError::Mismatch(format!(
                "{}: [run.probe] has both exposure_100us and exposures: give one",
                p.path.display()
            )));
        }
        let units: Vec<i64> = w
            .exposures
            .iter()
            .map(|s| (s * 1e4).round().max(1.0) as i64)
            .collect();
        let cycling = crate::io::open_v4l2_bracketed_probe(
            w.device,
            w.format,
            (w.size.0, w.size.1),
            w.fps,
            &units,
            w.settle_frames,
        )?;
        // The times the device was given (whole units of 100 µs).
        let times: Vec<f64> = units.iter().map(|u| *u as f64 * 1e-4).collect();
        bracketed(cycling, &times, calib, p)
    }
}

/// The sources' frame sizes against the calibrations.
fn check_sizes(
    p: &Pipeline,
    calib: &ProbeCalib,
    camera: &dyn CameraSource,
    probe: &dyn ProbeSource,
) -> Result<(), AssembleError> {
    let run = &p.file.run;
    let (cw, ch) = camera.size();
    if (cw, ch) != p.camera.size() {
        let from = match &run.camera {
            CameraSpec::Synthetic { .. } => "the synthetic camera".to_string(),
            CameraSpec::Replay { path, .. } => {
                relative(p, path).join("camera.rlr").display().to_string()
            }
            CameraSpec::Video { path, .. } | CameraSpec::Images { path, .. } => {
                relative(p, path).display().to_string()
            }
            CameraSpec::V4l2 { device, .. } => device.clone(),
        };
        return Err(AssembleError::Mismatch(format!(
            "camera {from} delivers {cw}x{ch} but {} is calibrated for {}x{}",
            p.path.display(),
            p.camera.size().0,
            p.camera.size().1
        )));
    }
    let (pw, ph) = probe.size();
    if (pw, ph) != (calib.lens.width, calib.lens.height) {
        let from = match &run.probe {
            ProbeSpec::Synthetic { .. } => "the synthetic probe".to_string(),
            ProbeSpec::Replay { path, .. } => {
                relative(p, path).join("probe.rlr").display().to_string()
            }
            ProbeSpec::Video { path, .. } | ProbeSpec::Images { path, .. } => {
                relative(p, path).display().to_string()
            }
            ProbeSpec::V4l2 { device, .. } => device.clone(),
        };
        let calib_file = match &run.probe_calib {
            Some(f) => relative(p, f).display().to_string(),
            None => "calib/demo-probe.toml (the default)".to_string(),
        };
        return Err(AssembleError::Mismatch(format!(
            "probe {from} delivers {pw}x{ph} but its calibration {calib_file} is for {}x{}",
            calib.lens.width, calib.lens.height
        )));
    }
    Ok(())
}

/// `probe` as it is, or merged in brackets of `exposures` through the calibration's response.
fn bracketed(
    probe: Box<dyn ProbeSource>,
    exposures: &[f64],
    calib: &ProbeCalib,
    p: &Pipeline,
) -> Result<Box<dyn ProbeSource>, AssembleError> {
    if exposures.is_empty() {
        return Ok(probe);
    }
    let Some(curve) = calib.response.clone() else {
        return Err(AssembleError::Mismatch(format!(
            "{}: [run.probe] exposures = {exposures:?} merges brackets through the probe's \
             response, but its calibration has no [response]: recover one with `relight calib \
             response DIR --calib PROBE.toml`",
            p.path.display()
        )));
    };
    Ok(Box::new(crate::io::bracket::BracketedProbe::new(
        probe, exposures, curve,
    )?))
}

/// The sink of a `[run]` section for frames of `size`.
///
/// # Errors
/// [`SourceError`] naming the directory or device.
pub fn sink(spec: &SinkSpec, size: (u32, u32)) -> Result<Box<dyn Sink>, SourceError> {
    Ok(match spec {
        SinkSpec::Null => Box::new(NullSink),
        SinkSpec::Png { dir } => Box::new(PngSink::new(dir)?),
        SinkSpec::Exr { dir } => Box::new(ExrSink::new(dir)?),
        SinkSpec::RawStdout => Box::new(RawStdoutSink::default()),
        SinkSpec::V4l2 { device } => open_v4l2_output(device, size.0, size.1)?,
        SinkSpec::Video { path, fps, quality } => {
            crate::bounds::fps("[run.sink] fps", *fps).map_err(|e| SourceError::Format {
                path: path.clone(),
                why: e.to_string(),
            })?;
            Box::new(VideoSink::create(path, size, *fps, quality)?)
        }
    })
}

/// Whether `p`'s scene has a real occluder whose shadows the light can be solved from (checked
/// before a bake, which can take minutes).
///
/// # Errors
/// [`AssembleError::Mismatch`] naming the pipeline file.
pub fn check_shadow_scene(p: &Pipeline) -> Result<(), AssembleError> {
    if p.file.scene.proxy.is_empty() {
        return Err(AssembleError::Mismatch(format!(
            "{}: the light from shadows is solved from the shadows of the scene's real occluders, \
             but it has no [[scene.proxy]] (see pipelines/shadows.toml)",
            p.path.display()
        )));
    }
    Ok(())
}

/// The light-from-shadows solver of `p` on `bundle` (`[run] light = { kind = "shadows" }`,
/// `relight still`, `relight demo --light shadows`, `relight bench shadows`): the scene must have
/// a real occluder and the bundle must be flat; then the pixels near the occluders' shadows are
/// observed ([`crate::inverse::observe::observe_bounced`], with the bake's strata, seed and
/// bounces).
///
/// # Errors
/// [`AssembleError::Mismatch`] naming the pipeline file and what it lacks.
pub fn shadow_light(
    p: &Pipeline,
    bundle: &crate::bundle::Bundle,
    settings: crate::inverse::ShadowSettings,
) -> Result<crate::inverse::ShadowLight, AssembleError> {
    check_shadow_scene(p)?;
    if bundle.nested().is_some() {
        return Err(AssembleError::Mismatch(format!(
            "{}: the light from shadows needs a flat bundle (remove [bake] fine_split)",
            p.path.display()
        )));
    }
    // The bundle's own bake settings (the pipeline's when it does not record them): the solve's
    // transport, bounces included, is the one its frames hold.
    let bake: crate::bake::BakeSpec =
        serde_json::from_value(bundle.meta().bake.clone()).unwrap_or_else(|_| p.file.bake.clone());
    let obs = crate::inverse::observe::observe_bounced(
        &p.camera,
        &p.scene,
        bundle.dome(),
        (bake.strata, bake.seed),
        bake.bounce_settings(),
        settings.max_pixels,
    );
    // With a room (`[near]`, its map model): the cells it hides carry no light of their own, and
    // its objects are solved beside the others.
    let room = match (&p.room, &p.file.near) {
        (Some(r), Some(n)) if n.model == crate::near::NearModel::Map => Some((r, n.samples)),
        _ => None,
    };
    let mut obs = obs;
    if let Some((r, _)) = room {
        crate::inverse::near::hide_cells_behind(&mut obs, bundle.dome(), &r.patches);
    }
    let mut light = crate::inverse::ShadowLight::new(obs, bundle.dome(), settings);
    if let Some((r, samples)) = room {
        let columns = light.near_columns(&p.scene, &r.patches, &r.groups(), samples);
        light = light.with_near(columns);
    }
    if let Some(f) = p.file.run.light.albedo_map() {
        apply_albedo_map(&mut light, p.camera.size(), &relative(p, f))?;
    }
    Ok(light)
}

/// Give `light` the albedo of its observed pixels from `file`, an EXR of the camera's `size`
/// (`relight albedo` writes one) in place of the scene model's.
///
/// # Errors
/// [`AssembleError::Mismatch`] naming the file: unreadable, of another size, or an observed
/// pixel's albedo not in `(0, MAX_ALBEDO]` ([`crate::inverse::albedo::MAX_ALBEDO`]) (a zero albedo would divide the frame by zero).
pub fn apply_albedo_map(
    light: &mut crate::inverse::ShadowLight,
    size: (u32, u32),
    file: &Path,
) -> Result<(), AssembleError> {
    let (w, h, px) = crate::image_io::read_exr_rgb(file).map_err(|why| {
        AssembleError::Mismatch(format!("reading the albedo map {}: {why}", file.display()))
    })?;
    if (w as u32, h as u32) != size {
        return Err(AssembleError::Mismatch(format!(
            "{}: the albedo map is {w}x{h}, but the camera is {}x{} (write it with relight albedo \
             from this pipeline)",
            file.display(),
            size.0,
            size.1
        )));
    }
    use crate::inverse::albedo::MAX_ALBEDO;
    let mut albedo = Vec::with_capacity(light.observation().pixels.len());
    for &j in &light.observation().pixels {
        let v = px[j as usize];
        if let Some(c) = v.iter().position(|&a| !(a > 0.0 && a <= MAX_ALBEDO)) {
            return Err(AssembleError::Mismatch(format!(
                "{}: the albedo of pixel ({}, {}) is {} in {}; expected in (0, {}] at \
                 every pixel the light is solved from",
                file.display(),
                j % size.0,
                j / size.0,
                v[c],
                ["red", "green", "blue"][c],
                MAX_ALBEDO
            )));
        }
        albedo.push(glam::Vec3::from_array(v));
    }
    light.set_albedo(albedo);
    Ok(())
}

/// One line describing a light-from-shadows observation, for the start of a run.
pub fn describe_shadow_light(light: &crate::inverse::ShadowLight) -> String {
    let obs = light.observation();
    let transport = match obs.bounce.bounces {
        0 => "direct light".to_string(),
        1 => "direct and 1 bounce, as the bundle's".to_string(),
        b => format!("direct and {b} bounces, as the bundle's"),
    };
    format!(
        "light: from the camera's shadows, {} pixels ({} in real shadows; transport: {transport}), \
         {} of {} cells unobservable from them",
        obs.pixels.len(),
        obs.shadowed_count(),
        obs.unobservable().len(),
        obs.shadow_coverage.len()
    )
}

/// The synthetic sources' noise at `level` (none at 0). One table per source: building it takes
/// a few tens of milliseconds.
fn frame_noise(level: f32) -> Option<Arc<crate::eval::synth::FrameNoise>> {
    (level > 0.0).then(|| Arc::new(crate::eval::synth::FrameNoise::new(level)))
}
