//! The stages on their threads, and the policies that connect them.
//!
//! ```text
//! camera source ──ring──▶ compositor ──ring──▶ sink
//! probe source ──ring──▶ lighting (sample, prune, blend) ──latest-value slot──▶ compositor
//! ```
//!
//! *Live*: the compositor takes the newest camera frame (older ones are dropped and counted) and the
//! newest published lighting, never waiting for a blend; a source with no free buffer reads into its
//! private spare and drops that frame. Latency stays bounded whatever a stage costs.
//! *Lossless*: every frame in order; sources wait for free buffers; the compositor applies each probe
//! frame whose timestamp is not after the camera frame's (and the first probe frame in any case, so
//! the first camera frames are lit), itself, in stream order — so two runs give identical output.
//!
//! Each stage is one function of `stages.rs`; [`run`] makes the links, starts the stages on scoped
//! threads, times the run on the calling thread, joins them and summarizes (`report.rs`).

use super::link::link;
use super::report::{Histograms, RunReport, histogram, summarize};
use super::stages::{
    CompositorTimes, Shared, SunLink, camera_stage, compositor_stage, lighting_stage, probe_stage,
    sink_stage, sun_link, sun_stage, timer,
};
use super::{PipelineError, Policy};
use crate::blend::temporal::{TemporalBlend, TemporalSettings};
use crate::blend::{BlendSums, ambient::AmbientFill, tiled::blend_into};
use crate::bundle::Bundle;
use crate::env::Sun;
use crate::inverse::{ShadowEstimate, ShadowLight};
use crate::light::{Choice, CutBudget, choose};
use crate::probe::filter::{LightFilter, LightFilterSpec};
use crate::probe::{ProbeSampler, ProbeWeights};
use crate::prune::Pruning;
use crate::stream::{CameraSource, ProbeData, ProbeImage, ProbeSource, Sink, VideoFrame};
use crate::sun::{SunFrames, SunLight};
use glam::Vec3;
use std::time::{Duration, Instant};

/// The text of a panic's payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

use crate::composite::{CompositePlan, Compositor, GainMap};

/// The lighting the compositor uses: blended sums and where they came from.
#[derive(Debug, Clone, Default)]
pub struct Lighting {
    /// The blend.
    pub sums: BlendSums,
    /// When its probe frame was captured (none before the first update).
    pub probe_captured: Option<Instant>,
    /// Its probe frame's stream timestamp.
    pub probe_timestamp_ns: u64,
    /// Cells kept.
    pub kept: usize,
    /// The error bound the light model declared (pruning's dropped energy fraction, the cut's
    /// estimate).
    pub estimated_error: f64,
    /// Probe pixels of this update left out as non-finite or negative.
    pub invalid_pixels: u64,
    /// The solve of a light from shadows (none with a probe).
    pub shadow: Option<ShadowEstimate>,
    /// The lighting-rate half of the composite of `sums` ([`crate::composite::GainMap`]): what
    /// each camera frame is composited with.
    pub gain: GainMap,
    /// Which update this is (1, 2, …; 0 before the first): the GPU compositor uploads the gain
    /// map when it changes.
    pub version: u64,
    /// Sources blended as disks of their own (`[run] sun`; 0 without, or while their frames are
    /// traced).
    pub suns: usize,
    /// Times the sources' frames were traced so far in this run.
    pub sun_traces: u64,
}

/// What the per-frame math needs.
#[derive(Clone, Copy)]
pub struct Method<'a> {
    /// The baked frames.
    pub bundle: &'a Bundle,
    /// The probe's pixel → cell table.
    pub sampler: &'a ProbeSampler,
    /// Per-source energy, for pruning and the cut.
    pub energy: &'a [f64],
    /// Per fine cell of a nested bundle, for the cut ([`crate::cut::fine_variation`]); empty for a
    /// flat bundle.
    pub variation: &'a [f64],
    /// The pruning rule of a flat bundle.
    pub pruning: Pruning,
    /// The cut's budget for a nested bundle (see [`crate::light`]).
    pub cut: CutBudget,
    /// Ambient fill of the cells pruning drops (`[run] ambient_fill`; flat bundles only).
    pub fill: Option<&'a AmbientFill>,
    /// Temporal reuse (`[run] temporal`): blend only the cells that changed onto the last blend.
    /// Ignored with `fill`.
    pub temporal: Option<TemporalSettings>,
    /// The light from shadows (`[run] light = { kind = "shadows" }`): the light input is then the
    /// camera's own frames, solved by a copy of this solver per stage.
    pub shadows: Option<&'a ShadowLight>,
    /// The bundle's raster plan ([`CompositePlan::new`]): the layout of every gain map, built once
    /// per run and shared by the stages.
    pub plan: &'a CompositePlan,
    /// The GPU path (`[run] backend = "gpu"`): the bundle on the GPU, which then blends and makes
    /// the gain map of each update and composites each camera frame. Not with `fill` or
    /// `temporal` (the pipeline file is refused).
    pub gpu: Option<&'a crate::gpu::GpuLighting>,
    /// The sun and lamps as sources of their own (`[run] sun`): the probe's light and the plain
    /// blend, on the CPU or the GPU (which adds the disks' light to its blend).
    pub sun: Option<&'a SunLight<'a>>,
    /// The temporal filter of each update's light (`[run] light_filter`;
    /// [`LightFilterSpec::OFF`] passes it unchanged).
    pub light_filter: LightFilterSpec,
    /// Draw the object's silhouette and its shadow's outline on every output frame
    /// (`relight run --overlay`; [`crate::composite::overlay::LiveOverlay`]).
    pub overlay: bool,
    /// A harmonic-image object (`[object] harmonics`): the object's pixels relit from its
    /// harmonic images at every update, on the CPU, from all cells' radiances and the sources
    /// of `sun`; the bundle's `O_i` are not shown. Not with `gpu`.
    pub harmonics: Option<&'a crate::harmonics::ObjectHarmonics>,
    /// Track the camera's per-channel gain (auto exposure, auto white balance) from the scene the
    /// object leaves unshadowed and scale the object's pixels by it
    /// ([`crate::composite::exposure`]; `[run] camera_gain = "track"`). CPU compositor only.
    pub track_exposure: bool,
}

/// What a stage that makes lighting updates keeps between them: the incremental blend of temporal
/// reuse, and the light-from-shadows solver (its warm start and `λ`) with its decoded frame (each
/// none when not in use). With temporal reuse the published [`Lighting`] is a copy of the sums,
/// since the latest-value slot hands its buffers round between stages.
#[derive(Debug)]
pub struct UpdateState {
    temporal: Option<TemporalBlend>,
    shadows: Option<ShadowLight>,
    linear: Vec<[f32; 3]>,
    /// The compositor that makes the gain map.
    compositor: Compositor,
    /// Updates made.
    updates: u64,
    /// The sun's frames and their tracing (with `[run] sun`).
    sun: Option<SunState>,
    /// The temporal filter of the light (`[run] light_filter`; its window 1 passes the light
    /// unchanged). Here, not in the probe source, so that a source that reconnects keeps it.
    filter: LightFilter,
}

/// An update's light with `[run] sun`: the dome's choice, the probe's invalid pixels, and the
/// sources to add (index into the stage's frames, radiance now).
type SunChoice = (Choice, u64, Vec<(usize, Vec3)>);

/// What a stage keeps of the sun between updates: the frames traced last, whether a trace is
/// pending, and the link to the background stage that traces (none: trace on this thread).
#[derive(Default)]
struct SunState {
    frames: Vec<SunFrames>,
    pending: bool,
    link: Option<SunLink>,
    /// The probe frame without its sources (reused).
    rest: Vec<f32>,
    /// Frames installed so far (traced here, or received from the background stage).
    traces: u64,
    /// The disks' light of one update, for the GPU path to add to its blend (reused).
    addend: BlendSums,
}

impl std::fmt::Debug for SunState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SunState")
            .field("frames", &self.frames.len())
            .field("pending", &self.pending)
            .field("background", &self.link.is_some())
            .finish()
    }
}

impl UpdateState {
    /// What the light filter did so far.
    pub fn filter_report(&self) -> crate::probe::filter::LightFilterReport {
        self.filter.report()
    }

    /// Hand the sun's tracing to a background stage (live runs): updates then never wait for it.
    pub fn trace_in_background(&mut self, link: SunLink) {
        if let Some(s) = &mut self.sun {
            s.link = Some(link);
        }
    }
}

impl<'a> Method<'a> {
    /// The plain method of a flat `bundle`: error-budget pruning at 1 % (the `[run]` default),
    /// the default cut, and nothing else — no ambient fill, temporal reuse, light from shadows,
    /// GPU, sun of its own, light filter, overlay or harmonic-image object. Set those with
    /// `Method { …, ..plain }`.
    pub fn plain(
        bundle: &'a Bundle,
        sampler: &'a ProbeSampler,
        energy: &'a [f64],
        plan: &'a CompositePlan,
    ) -> Self {
        Self {
            bundle,
            sampler,
            energy,
            variation: &[],
            pruning: Pruning::ErrorBudget { max_error: 0.01 },
            cut: CutBudget::default(),
            fill: None,
            temporal: None,
            shadows: None,
            plan,
            gpu: None,
            sun: None,
            light_filter: LightFilterSpec::OFF,
            overlay: false,
            harmonics: None,
            track_exposure: false,
        }
    }
}

impl Method<'_> {
    /// The probe frame sampled and its sources chosen (pruning or the cut): the first half of a
    /// lighting update, before the blend.
    ///
    /// # Errors
    /// [`PipelineError::Probe`] when the frame does not fit the probe's calibration.
    pub fn choose(&self, probe: &ProbeImage) -> Result<(ProbeWeights, Choice), PipelineError> {
        self.choose_frame(&probe.view(), None)
    }

    /// [`Method::choose`] of any probe frame (with `[run] sun`, the frame without its sources),
    /// its radiance through `filter` (`[run] light_filter`) first when there is one.
    fn choose_frame(
        &self,
        frame: &crate::probe::ProbeFrame<'_>,
        filter: Option<&mut LightFilter>,
    ) -> Result<(ProbeWeights, Choice), PipelineError> {
        let mut w = self.sampler.sample(frame)?;
        if let Some(f) = filter {
            f.apply(&mut w.radiance);
        }
        let c = choose(
            self.bundle,
            self.energy,
            self.variation,
            self.pruning,
            self.cut,
            &w.radiance,
        );
        Ok((w, c))
    }

    /// The state a stage keeps between its updates.
    pub fn new_state(&self) -> UpdateState {
        UpdateState {
            temporal: self
                .temporal
                .filter(|_| self.fill.is_none())
                .map(TemporalBlend::new),
            shadows: self.shadows.cloned(),
            linear: Vec::new(),
            compositor: Compositor::default(),
            updates: 0,
            sun: self.sun.map(|_| SunState::default()),
            filter: LightFilter::new(self.light_filter),
        }
    }

    /// With `[run] sun`: the sources of `probe` out of the dome. Returns the choice of dome
    /// sources, the invalid pixels, and the sources to add (index into the state's frames, their
    /// radiance now); `None` when the frames for them are not there yet (the dome takes the
    /// whole probe).
    fn choose_with_sun(
        &self,
        light: &SunLight<'_>,
        sun: &mut SunState,
        linear: &mut Vec<[f32; 3]>,
        probe: &ProbeImage,
        filter: &mut LightFilter,
    ) -> Result<Option<SunChoice>, PipelineError> {
        decode(probe, linear);
        let frame: &[f32] = bytemuck::cast_slice(linear);
        let found = light
            .detector
            .detect_all(frame, light.settings.max_sources, &mut sun.rest);
        if let Some(link) = &sun.link {
            while let Ok(frames) = link.results.try_recv() {
                sun.frames = frames;
                sun.pending = false;
                sun.traces += 1;
            }
        }
        if found.is_empty() {
            return Ok(None);
        }
        let disks: Vec<Sun> = found.iter().map(|g| g.sun).collect();
        if !light.fresh(&sun.frames, &disks) {
            match &sun.link {
                Some(link) => {
                    if !sun.pending && link.requests.try_send(disks.clone()).is_ok() {
                        sun.pending = true;
                    }
                }
                None => {
                    sun.frames = light.tracer.trace(&disks);
                    sun.traces += 1;
                }
            }
        }
        // Each source with frames close enough comes out of the dome and is blended as its disk;
        // one without stays in the dome until its frames are traced.
        let usable = light.usable(&sun.frames, &disks);
        if usable.iter().all(Option::is_none) {
            return Ok(None);
        }
        if usable.iter().any(Option::is_none) {
            // Only the blended sources leave the dome.
            sun.rest.clear();
            sun.rest.extend_from_slice(frame);
            for (g, _) in found.iter().zip(&usable).filter(|(_, k)| k.is_some()) {
                g.remove_from(&mut sun.rest);
            }
        }
        let add = found
            .iter()
            .zip(&usable)
            .filter_map(|(g, k)| k.map(|k| (k, g.sun.radiance.as_vec3())))
            .collect();
        let (w, c) = self.choose_frame(
            &crate::probe::ProbeFrame::Linear {
                width: probe.width,
                height: probe.height,
                data: &sun.rest,
            },
            Some(filter),
        )?;
        Ok(Some((c, w.invalid_pixels, add)))
    }

    /// One lighting update into `into`: the light of `probe` (a probe frame, or with the light from
    /// shadows a camera frame, solved by the state's solver), its sources chosen and blended.
    ///
    /// # Errors
    /// As [`Method::choose`].
    pub fn update(
        &self,
        probe: &ProbeImage,
        state: &mut UpdateState,
        into: &mut Lighting,
    ) -> Result<(), PipelineError> {
        let mut suns: Vec<(usize, Vec3)> = Vec::new();
        let (c, invalid) = match &mut state.shadows {
            Some(light) => {
                decode(probe, &mut state.linear);
                let mut est = light.estimate(&state.linear);
                state.filter.apply(&mut est.radiance);
                let c = choose(
                    self.bundle,
                    self.energy,
                    self.variation,
                    self.pruning,
                    self.cut,
                    &est.radiance,
                );
                into.shadow = Some(ShadowEstimate {
                    radiance: Vec::new(),
                    ..est
                });
                // Unusable camera pixels are the solver's business (its report), not the probe's.
                (c, 0)
            }
            None => {
                let with_sun = match (self.sun, &mut state.sun) {
                    (Some(light), Some(sun)) => self.choose_with_sun(
                        light,
                        sun,
                        &mut state.linear,
                        probe,
                        &mut state.filter,
                    )?,
                    _ => None,
                };
                match with_sun {
                    Some((c, invalid, add)) => {
                        suns = add;
                        (c, invalid)
                    }
                    None => {
                        let (w, c) = self.choose_frame(&probe.view(), Some(&mut state.filter))?;
                        (c, w.invalid_pixels)
                    }
                }
            }
        };
        if let Some(gpu) = self.gpu {
            // The sun's disks are not planes of the bundle: their light, summed here as the CPU
            // path adds it to its blend, goes to the GPU as an addend of the blend.
            let addend = match &mut state.sun {
                Some(sun) if !suns.is_empty() => {
                    let a = &mut sun.addend;
                    for (set, layout) in [
                        (&mut a.object, &self.bundle.region().object),
                        (&mut a.unshadowed, &self.bundle.region().influence),
                        (&mut a.shadow, &self.bundle.region().influence),
                    ] {
                        set.clear();
                        set.resize(layout.len(), [0.0; 3]);
                    }
                    let add: Vec<(&SunFrames, Vec3)> =
                        suns.iter().map(|&(k, l)| (&sun.frames[k], l)).collect();
                    SunFrames::add_all(&add, a);
                    Some(&*a)
                }
                _ => None,
            };
            gpu.update(
                &c.weights,
                &c.report.kept,
                addend,
                None,
                self.plan,
                &mut into.gain,
            )?;
            into.kept = c.report.kept.len() + suns.len();
            into.estimated_error = c.report.dropped_energy_fraction;
        } else {
            let fill = self.fill.filter(|_| self.bundle.nested().is_none());
            match (fill, &mut state.temporal) {
                (Some(fill), _) => {
                    let (_, mean) = fill.blend(
                        self.bundle,
                        &c.weights,
                        self.energy,
                        &c.report.kept,
                        &mut into.sums,
                    );
                    into.kept = c.report.kept.len() + 1;
                    into.estimated_error =
                        AmbientFill::bound(&c.weights, self.energy, &c.report.kept, mean);
                }
                (None, Some(t)) => {
                    t.update(self.bundle, &c.weights, &c.report.kept, self.energy);
                    into.sums.clone_from(t.sums());
                    into.kept = c.report.kept.len();
                    into.estimated_error = c.report.dropped_energy_fraction
                        + t.stale_fraction(&c.weights, &c.report.kept, self.energy);
                }
                (None, None) => {
                    blend_into(self.bundle, &c.weights, &c.report.kept, &mut into.sums);
                    if let Some(sun) = &state.sun {
                        let add: Vec<(&SunFrames, Vec3)> =
                            suns.iter().map(|&(k, l)| (&sun.frames[k], l)).collect();
                        SunFrames::add_all(&add, &mut into.sums);
                    }
                    into.kept = c.report.kept.len() + suns.len();
                    into.estimated_error = c.report.dropped_energy_fraction;
                }
            }
            match (self.harmonics, &state.sun) {
                (Some(h), Some(sun)) => {
                    let sources: Vec<(glam::DVec3, Vec3)> = suns
                        .iter()
                        .map(|&(k, l)| sun.frames[k].point_source(l))
                        .collect();
                    h.relight_with_sources(&c.weights, &sources, &mut into.sums.object_radiance);
                }
                (Some(h), None) => h.relight_into(&c.weights, &mut into.sums.object_radiance),
                (None, _) => into.sums.object_radiance.clear(),
            }
            state
                .compositor
                .gain_map(self.plan, self.bundle, &into.sums, &mut into.gain)?;
        }
        state.updates += 1;
        into.suns = suns.len();
        into.sun_traces = state.sun.as_ref().map_or(0, |s| s.traces);
        into.version = state.updates;
        into.probe_captured = Some(probe.captured);
        into.probe_timestamp_ns = probe.timestamp_ns;
        into.invalid_pixels = invalid;
        Ok(())
    }
}

/// A camera frame carried as a probe image (sRGB bytes, or linear floats) as linear RGB.
fn decode(frame: &ProbeImage, out: &mut Vec<[f32; 3]>) {
    out.clear();
    match &frame.data {
        ProbeData::Srgb8(bytes) => crate::color::decode_srgb8_into(bytes, out),
        ProbeData::Linear(v) => out.extend(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]])),
    }
}

/// When to stop, and how the report cuts the run into windows.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Wall-clock duration.
    pub duration: Option<Duration>,
    /// Camera frames.
    pub frames: Option<u64>,
    /// Length of the report's latency windows (default a minute).
    pub window: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            duration: None,
            frames: None,
            window: Duration::from_secs(60),
        }
    }
}

/// The joined result of a stage, or its panic as the run's error (the first panic wins over any
/// error it caused in the other stages).
fn joined<T>(
    stage: &'static str,
    r: std::thread::Result<T>,
    panic: &mut Option<PipelineError>,
) -> Option<T> {
    match r {
        Ok(v) => Some(v),
        Err(p) => {
            panic.get_or_insert(PipelineError::StagePanic {
                stage,
                message: panic_message(p.as_ref()),
            });
            None
        }
    }
}

/// Run the stages until a source ends or a limit is reached.
///
/// # Errors
/// The first error of any stage (a source, the probe sampler, the compositor, the sink), or the
/// first stage that panicked.
pub fn run(
    method: &Method<'_>,
    mut camera: Box<dyn CameraSource>,
    mut probe: Box<dyn ProbeSource>,
    mut sink: Box<dyn Sink>,
    policy: Policy,
    limits: Limits,
    ring: usize,
) -> Result<RunReport, PipelineError> {
    let live = policy == Policy::Live;
    let (w, h) = camera.size();
    // The light input: the probe's frames, or copies of the camera's (the light from shadows).
    let shadows = method.shadows.is_some();
    let (pw, ph) = if shadows { (w, h) } else { probe.size() };
    let (mut cam_tx, mut cam_rx) = link(ring, 3, || VideoFrame::new(w, h));
    let (mut probe_tx, probe_rx) = link(ring, 3, || ProbeImage::new(pw, ph));
    let (tee, probe_tx) = if shadows {
        (Some(&mut probe_tx), None)
    } else {
        (None, Some(&mut probe_tx))
    };
    let (mut out_tx, mut out_rx) = link(ring, 3, || VideoFrame::new(w, h));
    let (mut light_in, mut light_out) =
        triple_buffer::TripleBuffer::new(&Lighting::default()).split();
    let sh = Shared::new(live, limits);
    // Live: a lighting stage of its own; lossless: the compositor applies probe frames itself.
    let (lighting_rx, compositor_rx) = if live {
        (Some(probe_rx), None)
    } else {
        (None, Some(probe_rx))
    };

    let mut panic = None;
    let (light_live, comp, (lat, windows), memory) = std::thread::scope(|s| {
        let sh = &sh;
        let (cam, cam_tx) = (camera.as_mut(), &mut cam_tx);
        let camera_thread = s.spawn(move || camera_stage(sh, cam, cam_tx, tee));
        let probe_source = probe.as_mut();
        let probe_thread = s.spawn(move || {
            if let Some(tx) = probe_tx {
                probe_stage(sh, probe_source, tx);
            }
        });
        // The sun's background stage (live runs with `[run] sun`).
        let (sun_link, sun_thread) = match (&method.sun, lighting_rx.is_some()) {
            (Some(light), true) => {
                let (link, requests, results) = sun_link();
                let tracer = light.tracer;
                let t = s.spawn(move || sun_stage(sh, tracer, requests, results));
                (Some(link), Some(t))
            }
            _ => (None, None),
        };
        let lighting =
            s.spawn(move || lighting_stage(sh, method, lighting_rx, &mut light_in, sun_link));
        let compositor = s.spawn(|| {
            compositor_stage(
                sh,
                method,
                &mut cam_rx,
                compositor_rx,
                &mut light_out,
                &mut out_tx,
                (w, h),
            )
        });
        let sinker = s.spawn(|| sink_stage(sh, sink.as_mut(), &mut out_rx));
        let memory = timer(sh);
        joined("camera source", camera_thread.join(), &mut panic);
        joined("probe source", probe_thread.join(), &mut panic);
        let light_live =
            joined("lighting", lighting.join(), &mut panic).unwrap_or_else(|| (histogram(), 0));
        if let Some(t) = sun_thread {
            joined("sun", t.join(), &mut panic);
        }
        let comp = joined("compositor", compositor.join(), &mut panic).unwrap_or_else(|| {
            CompositorTimes {
                age: histogram(),
                composite: histogram(),
                lighting: histogram(),
                probe_dropped: 0,
                flicker: None,
                camera_gain: None,
            }
        });
        let sunk =
            joined("sink", sinker.join(), &mut panic).unwrap_or_else(|| (histogram(), Vec::new()));
        (light_live, comp, sunk, memory)
    });
    if let Some(e) = panic.or_else(|| sh.error.lock().ok().and_then(|mut e| e.take())) {
        return Err(e);
    }
    let mut warnings = camera.warnings();
    warnings.extend(probe.warnings());
    let (light, probe_dropped) = if live {
        (light_live.0, light_live.1 + comp.probe_dropped)
    } else {
        (comp.lighting, light_live.1 + comp.probe_dropped)
    };
    let mut report = summarize(
        &sh,
        warnings,
        Histograms {
            latency: lat,
            age: comp.age,
            lighting: light,
            composite: comp.composite,
        },
        probe_dropped,
        cam_rx.dropped(),
        memory,
        windows,
    );
    report.flicker = comp.flicker;
    report.camera_gain = comp.camera_gain;
    report.camera_source = camera.describe();
    report.probe_source = probe.describe();
    report.backend = match method.gpu {
        Some(g) => format!("gpu: {}", g.context().describe()),
        None => "cpu".into(),
    };
    Ok(report)
}
