//! Steady light (issue 16), measured on the live pipeline: a static synthetic day with per-frame
//! sensor noise in the camera and the probe, composited with and without the light filter.
//!
//! - **Flicker**: the run report's ([`crate::pipeline::flicker`]): the relative temporal standard
//!   deviation of the composite's mean over the shadowed pixels and over the object pixels.
//! - **Step response**: a cloud over the sun: from `at_s` on the probe's sun pixels (those above a
//!   tenth of the first frame's brightest luminance) scaled by `factor`, the camera unchanged (a
//!   uniform scale of the whole sky would change no shadow ratio); the time from the first
//!   stepped probe frame until the composites delivered to the sink stay within 2 % of their new
//!   level, in the shadowed pixels' mean and in the object pixels' (the slower of the two), and
//!   the overshoot: how far past the new level, in the step's direction, either ever goes, as a
//!   fraction of the new level.
//! - **The camera's own noise passes through**: the temporal standard deviation of each pixel of
//!   the unshadowed ground (gain at least 0.99 in the first frame's map), in the composites and in
//!   the camera frames (regenerated from the day and the frame's seed), averaged over the pixels.

use crate::composite::{CompositePlan, GainMap};
use crate::eval::synth::FrameNoise;
use crate::eval::synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe};
use crate::pipeline::flicker::{Flicker, pixel_sets, strided};
use crate::pipeline::{Limits, Method, Policy, ProbeData, ProbeImage, ProbeSource, RunReport};
use crate::stream::{Sink, SourceError, VideoFrame};
use serde::Serialize;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A probe source whose light is scaled by `factor` from its stream time `at_ns` on; it notes
/// when it delivered the first stepped frame.
struct StepProbe {
    inner: SyntheticProbe,
    at_ns: u64,
    factor: f32,
    stepped: Arc<Mutex<Option<Instant>>>,
    /// Luminance above which a pixel is the sun's (from the first frame).
    sun_above: Option<f32>,
}

impl ProbeSource for StepProbe {
    fn size(&self) -> (u32, u32) {
        self.inner.size()
    }

    fn next(&mut self, img: &mut ProbeImage) -> Result<bool, SourceError> {
        let more = self.inner.next(img)?;
        let ProbeData::Linear(v) = &mut img.data else {
            return Ok(more);
        };
        let lum = |p: &[f32]| crate::color::luminance(glam::Vec3::new(p[0], p[1], p[2]));
        let above = *self
            .sun_above
            .get_or_insert_with(|| 0.1 * v.chunks_exact(3).map(lum).fold(0.0f32, f32::max));
        if img.timestamp_ns >= self.at_ns {
            for p in v.chunks_exact_mut(3) {
                if lum(p) > above {
                    p.iter_mut().for_each(|x| *x *= self.factor);
                }
            }
            self.stepped
                .lock()
                .expect("step")
                .get_or_insert(img.captured);
        }
        Ok(more)
    }
}

/// What the sink keeps: per composite its timestamp and the shadowed pixels' mean, and per
/// watched ground pixel the sums of its composite and camera values and their squares.
#[derive(Debug, Default)]
struct Seen {
    /// When the sink received the composite, and the means over the shadowed and the object
    /// pixels.
    means: Vec<(Instant, f64, f64)>,
    /// `(Σ composite, Σ composite², Σ camera, Σ camera²)` per watched byte.
    ground: Vec<[f64; 4]>,
    frames: u64,
}

struct MeterSink {
    shadow: Arc<Vec<usize>>,
    object: Arc<Vec<usize>>,
    ground: Arc<Vec<usize>>,
    day: Arc<SyntheticDay>,
    noise: Option<Arc<FrameNoise>>,
    seen: Arc<Mutex<Seen>>,
    camera: Vec<u8>,
    decode: [f32; 256],
}

impl Sink for MeterSink {
    fn write(&mut self, frame: &VideoFrame) -> Result<(), SourceError> {
        let now = Instant::now();
        let mean = |set: &[usize]| {
            set.iter()
                .map(|&o| f64::from(self.decode[usize::from(frame.data[o])]))
                .sum::<f64>()
                / set.len().max(1) as f64
        };
        let (shadow, object) = (mean(&self.shadow), mean(&self.object));
        // The camera's frame of this sequence number, as the source made it.
        self.camera.resize(frame.data.len(), 0);
        self.day
            .camera_at(frame.timestamp_ns as f64 * 1e-9, &mut self.camera);
        if let Some(n) = &self.noise {
            n.apply_srgb8(&mut self.camera, frame.seq);
        }
        let mut seen = self.seen.lock().expect("meter");
        seen.means.push((now, shadow, object));
        seen.frames += 1;
        if seen.ground.len() != self.ground.len() {
            seen.ground = vec![[0.0; 4]; self.ground.len()];
        }
        for (s, &o) in seen.ground.iter_mut().zip(self.ground.iter()) {
            let (a, b) = (f64::from(frame.data[o]), f64::from(self.camera[o]));
            *s = [s[0] + a, s[1] + a * a, s[2] + b, s[3] + b * b];
        }
        Ok(())
    }
}

/// One run's figures.
#[derive(Debug, Clone, Serialize)]
pub struct FlickerRow {
    /// `static` or `step ×F`.
    pub sky: String,
    /// The light filter's window (1: off).
    pub window: u32,
    /// Sensor noise level of both sources.
    pub noise: f32,
    /// The run report's flicker (static runs).
    pub flicker: Option<Flicker>,
    /// Step runs: ms from the first stepped probe frame until the shadows stay within 2 % of
    /// their new level (`None`: never).
    pub step_response_ms: Option<f64>,
    /// Step runs: the largest excursion past the new level in the step's direction, a fraction
    /// of the new level.
    pub overshoot: Option<f64>,
    /// Mean temporal standard deviation (codes) of the unshadowed ground's bytes: composite,
    /// camera.
    pub ground_noise_codes: (f64, f64),
    /// Frames composited.
    pub frames: u64,
    /// Frames dropped anywhere.
    pub dropped: u64,
}

/// What [`run`] needs: the method (its bundle and what is built from it once) and the day.
pub struct FlickerSetup<'a> {
    /// The method (its light filter is replaced per run).
    pub method: Method<'a>,
    /// The static day (two keyframes, a period long enough to stand still).
    pub day: Arc<SyntheticDay>,
}

/// The shadowed pixels and the object pixels (byte offsets of their green channel), and the
/// watched bytes of the unshadowed ground, of `map`: at most `cap` each, evenly strided.
pub fn watch_sets(
    plan: &CompositePlan,
    map: &GainMap,
    cap: usize,
) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let sets = pixel_sets(plan, map);
    let green = |v: Vec<usize>| strided(v, cap).into_iter().map(|p| 3 * p + 1).collect();
    let ground = sets
        .unshadowed
        .iter()
        .flat_map(|&p| [3 * p, 3 * p + 1, 3 * p + 2])
        .collect();
    (
        green(sets.shadowed),
        green(sets.object),
        strided(ground, cap),
    )
}

/// One live run of `seconds`: the static day (or a step of `factor` at `step_at_s`) with sensor
/// noise `noise` in both sources and the light filter of `window`.
///
/// # Errors
/// The pipeline's.
pub fn run(
    s: &FlickerSetup<'_>,
    window: u32,
    noise: f32,
    step: Option<(f64, f32)>,
    seconds: f64,
) -> Result<FlickerRow, crate::pipeline::PipelineError> {
    let mut method = s.method;
    method.light_filter.window = window;
    let frame_noise = (noise > 0.0).then(|| Arc::new(FrameNoise::new(noise)));
    // The sets from a noise-free update of the static sky.
    let mut probe = SyntheticProbe::new(s.day.clone(), 10.0).expect("10 Hz");
    let (pw, ph) = probe.size();
    let mut img = ProbeImage::new(pw, ph);
    probe
        .next(&mut img)
        .map_err(crate::pipeline::PipelineError::from)?;
    let mut state = method.new_state();
    let mut first = crate::pipeline::Lighting::default();
    method.update(&img, &mut state, &mut first)?;
    let (shadow, object, ground) = watch_sets(method.plan, &first.gain, 4096);
    let seen = Arc::new(Mutex::new(Seen::default()));
    let sink = MeterSink {
        shadow: Arc::new(shadow),
        object: Arc::new(object),
        ground: Arc::new(ground),
        day: s.day.clone(),
        noise: frame_noise.clone(),
        seen: seen.clone(),
        camera: Vec::new(),
        decode: crate::color::srgb8_to_linear_table(),
    };
    let camera = SyntheticCamera::new(s.day.clone(), 30.0)
        .expect("30 fps")
        .with_noise(frame_noise.clone());
    let inner = SyntheticProbe::new(s.day.clone(), 10.0)
        .expect("10 Hz")
        .with_noise(frame_noise);
    let stepped = Arc::new(Mutex::new(None));
    let probe: Box<dyn ProbeSource> = match step {
        Some((at, factor)) => Box::new(StepProbe {
            inner,
            at_ns: (at * 1e9) as u64,
            factor,
            stepped: stepped.clone(),
            sun_above: None,
        }),
        None => Box::new(inner),
    };
    let report: RunReport = crate::pipeline::run(
        &method,
        Box::new(camera),
        probe,
        Box::new(sink),
        Policy::Live,
        Limits {
            duration: Some(Duration::from_secs_f64(seconds)),
            ..Default::default()
        },
        2,
    )?;
    let seen = seen.lock().expect("meter");
    let ground_noise = ground_noise(&seen.ground, seen.frames);
    let at = *stepped.lock().expect("step");
    let (step_response_ms, overshoot) = match (step, at) {
        (Some((_, factor)), Some(at)) => {
            let down = factor < 1.0;
            let shadow: Vec<(Instant, f64)> = seen.means.iter().map(|m| (m.0, m.1)).collect();
            let object: Vec<(Instant, f64)> = seen.means.iter().map(|m| (m.0, m.2)).collect();
            // A cloud over the sun lightens the shadows and darkens the object.
            let (rs, os) = step_response(&shadow, at, !down);
            let (ro, oo) = step_response(&object, at, down);
            let r = match (rs, ro) {
                (Some(a), Some(b)) => Some(a.max(b)),
                _ => None,
            };
            (r, Some(os.max(oo)))
        }
        _ => (None, None),
    };
    Ok(FlickerRow {
        sky: match step {
            Some((_, f)) => format!("step ×{f}"),
            None => "static".into(),
        },
        window,
        noise,
        flicker: step.is_none().then_some(report.flicker).flatten(),
        step_response_ms,
        overshoot,
        ground_noise_codes: ground_noise,
        frames: report.frames_out,
        dropped: report.dropped.camera_source + report.dropped.compositor + report.dropped.sink,
    })
}

/// Mean over the watched bytes of their temporal standard deviation: composite, camera.
fn ground_noise(sums: &[[f64; 4]], n: u64) -> (f64, f64) {
    if n < 2 || sums.is_empty() {
        return (0.0, 0.0);
    }
    let n = n as f64;
    let sd = |s: f64, s2: f64| ((s2 - s * s / n) / (n - 1.0)).max(0.0).sqrt();
    let (a, b) = sums.iter().fold((0.0, 0.0), |(a, b), s| {
        (a + sd(s[0], s[1]), b + sd(s[2], s[3]))
    });
    (a / sums.len() as f64, b / sums.len() as f64)
}

/// `(ms until the level stays within 2 % of the new one, overshoot)` of the shadowed pixels'
/// means of the camera frames captured after the first stepped probe frame (`at`); the new level
/// is the mean of the last third of them. `down`: the step darkens.
pub fn step_response(means: &[(Instant, f64)], at: Instant, down: bool) -> (Option<f64>, f64) {
    let after: Vec<(Instant, f64)> = means.iter().copied().filter(|&(t, _)| t >= at).collect();
    if after.len() < 6 {
        return (None, 0.0);
    }
    let tail = &after[2 * after.len() / 3..];
    let level = tail.iter().map(|&(_, m)| m).sum::<f64>() / tail.len() as f64;
    let settled = match after
        .iter()
        .rposition(|&(_, m)| ((m - level) / level).abs() > 0.02)
    {
        None => Some(after[0].0),
        Some(k) => after.get(k + 1).map(|&(t, _)| t),
    };
    let overshoot = after
        .iter()
        .map(|&(_, m)| {
            if down {
                (level - m) / level
            } else {
                (m - level) / level
            }
        })
        .fold(0.0f64, f64::max);
    (
        settled.map(|t| t.duration_since(at).as_secs_f64() * 1e3),
        overshoot,
    )
}
