//! One lighting update, apart from the threads that run it: a light input (a probe frame, or a
//! camera frame whose shadows are solved for the light) → the sources chosen → their blend →
//! the gain map the compositor applies to every camera frame until the next update.
//!
//! [`Method`] says what a run does at each update, as one value of each choice — where the light
//! comes from ([`LightInput`]), how the chosen sources are blended ([`Blend`]), which sources are
//! chosen ([`LightModel`]) and what makes the object's pixels ([`Object`]) — so that a combination
//! the pipeline file refuses (`[run] temporal` with ambient fill, the GPU with temporal reuse) has no
//! value here. [`super::RunMode`] checks a pipeline file's `[run]` against the same choices before
//! any of this is built.

use super::PipelineError;
use crate::blend::temporal::{TemporalBlend, TemporalSettings};
use crate::blend::{BlendSums, ambient::AmbientFill, tiled::blend_into};
use crate::bundle::Bundle;
use crate::composite::{CompositePlan, Compositor, GainMap};
use crate::env::Sun;
use crate::inverse::{ShadowEstimate, ShadowLight, SunSearch};
use crate::light::{Choice, LightModel};
use crate::near::NearLight;
use crate::probe::filter::{LightFilter, LightFilterSpec};
use crate::probe::{ProbeSampler, ProbeWeights};
use crate::stream::{ProbeData, ProbeImage};
use crate::sun::{SunFrames, SunLight};
use glam::Vec3;
use std::time::Instant;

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
    /// How well that solve explains the camera frame: whether the frame is of the modelled scene
    /// ([`crate::inverse::fit`]; none with a probe).
    pub fit: Option<crate::inverse::fit::SceneFit>,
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
    /// The unshadowed scene's reference pixels of this lighting, `(frame pixel, ρ Σ rᵢ Sᵢ)`
    /// ([`crate::composite::exposure::reference_pixels`]), for the compositor's check that the
    /// camera still holds its calibration against the probe's light
    /// ([`Method::measures_exposure`]; empty otherwise).
    pub exposure_reference: Vec<(u32, [f32; 3])>,
}

/// Where each update's light comes from (`[run] light`, `[run] sun`).
#[derive(Clone, Copy)]
pub enum LightInput<'a> {
    /// The probe's frames, sampled on the dome.
    Probe,
    /// The probe's frames, their sun and lamps found, taken out of the dome and blended as disks
    /// of their own (`[run] sun`), on the CPU or the GPU (which adds the disks' light to its
    /// blend).
    ProbeWithSun(&'a SunLight<'a>),
    /// The camera's own frames, the light solved from the real occluders' shadows (`[run] light
    /// = { kind = "shadows" }`) by a copy of this solver per stage. The probe is not read.
    Shadows(&'a ShadowLight),
    /// The light from shadows with the suns (and lamps) found in them as disks of their own
    /// (`[run] light = { kind = "shadows" }` with `[run] sun`): the solver searches for them
    /// ([`ShadowLight::estimate_with_suns`]) and the sun stage traces their frames as for the
    /// probe's.
    ShadowsWithSun(&'a ShadowLight, &'a SunLight<'a>),
    /// The probe's frames through a room's radiance map (`[near]`): each patch's radiance from
    /// the pixels that see it, blended with its frames beside the dome, which gets the pixels
    /// beyond the map.
    ProbeWithNear(&'a NearLight),
    /// The camera's frames, the light solved from the real occluders' shadows with the room's
    /// patches (one radiance per object of its mesh) as unknowns beside the cells (`[near]` with
    /// `[run] light = { kind = "shadows" }`; the solver holds their columns), blended with the
    /// patches' frames.
    ShadowsWithNear(&'a ShadowLight, &'a NearLight),
}

/// How the chosen sources are blended and composited (`[run] ambient_fill`, `temporal`,
/// `backend`).
#[derive(Clone, Copy)]
pub enum Blend<'a> {
    /// The kept sources' planes summed on the CPU.
    Plain,
    /// The cells pruning drops filled at their mean radiance through one precomputed frame
    /// (`[run] ambient_fill`; a flat bundle's: a nested one is blended plainly).
    AmbientFill(&'a AmbientFill),
    /// Only the cells that changed blended onto the last blend (`[run] temporal`).
    Temporal(TemporalSettings),
    /// The bundle on the GPU, which blends and makes the gain map of each update and composites
    /// each camera frame (`[run] backend = "gpu"`).
    Gpu(&'a crate::gpu::GpuLighting),
}

/// What makes the object's pixels.
#[derive(Clone, Copy)]
pub enum Object<'a> {
    /// The bundle's own frames `O_i`, blended.
    Bundle,
    /// Its harmonic images (`[object] harmonics`), relit at every update on the CPU from all
    /// cells' radiances and the sources of `[run] sun`; the bundle's `O_i` are not shown.
    Harmonics(&'a crate::harmonics::ObjectHarmonics),
}

/// What the per-update and per-frame math needs.
#[derive(Clone, Copy)]
pub struct Method<'a> {
    /// The baked frames.
    pub bundle: &'a Bundle,
    /// The probe's pixel → cell table.
    pub sampler: &'a ProbeSampler,
    /// Per-source energy, for pruning and the cut.
    pub energy: &'a [f64],
    /// The bundle's raster plan ([`CompositePlan::new`]): the layout of every gain map, built once
    /// per run and shared by the stages.
    pub plan: &'a CompositePlan,
    /// Which sources each update blends: a flat bundle's pruning, a nested one's cut.
    pub model: LightModel<'a>,
    /// Where the light comes from.
    pub light: LightInput<'a>,
    /// How it is blended.
    pub blend: Blend<'a>,
    /// What makes the object's pixels.
    pub object: Object<'a>,
    /// The temporal filter of each update's light (`[run] light_filter`;
    /// [`LightFilterSpec::OFF`] passes it unchanged).
    pub light_filter: LightFilterSpec,
    /// Draw the object's silhouette and its shadow's outline on every output frame
    /// (`relight run --overlay`; [`crate::composite::overlay::LiveOverlay`]).
    pub overlay: bool,
    /// Track the camera's per-channel gain (auto exposure, auto white balance) from the scene the
    /// object leaves unshadowed and scale the object's pixels by it
    /// ([`crate::composite::exposure`]; `[run] camera_gain = "track"`). The CPU compositor only:
    /// ignored with [`Blend::Gpu`] (the pipeline file is refused).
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
    /// The plan's influence pixels' frame pixels, for the exposure check's reference (made at the
    /// first update that needs them).
    influence: Vec<u32>,
    /// With `[near]`: the probe frame beyond the map, the patches' light filter (the dome's is
    /// `filter`), and the patches' sums handed to the GPU.
    near: Option<NearState>,
}

/// What a stage keeps for `[near]` between updates.
#[derive(Debug)]
struct NearState {
    rest: Vec<f32>,
    /// With the light from shadows: each patch's radiance from the last solve that gave it.
    last: Vec<Vec3>,
    filter: LightFilter,
    addend: crate::blend::BlendSums,
}

/// The lighting stage's end of the sun stage: disks to trace go one way (at most one request in
/// flight), their frames come back; with the light from shadows, so do the searches for suns in
/// the shadows (seconds each: the lighting goes on with the disks it has meanwhile).
pub struct SunLink {
    /// Disks whose frames are wanted.
    pub requests: crossbeam::channel::Sender<Vec<Sun>>,
    /// Their frames.
    pub results: crossbeam::channel::Receiver<Vec<SunFrames>>,
    /// Searches for suns in the shadows to run.
    pub searches: crossbeam::channel::Sender<SearchRequest>,
    /// Their solvers, searched.
    pub searched: crossbeam::channel::Receiver<SearchDone>,
    /// Set when this end is dropped (the lighting stage has ended): a search under way stops.
    pub gone: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Drop for SunLink {
    fn drop(&mut self) {
        self.gone.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// A search for suns in the shadows for the sun stage: a copy of the solver and the camera frame
/// it searches ([`ShadowLight::estimate_with_suns`]).
pub struct SearchRequest {
    /// The solver (its observation grows by the shadow edges' pixels on the first search).
    pub solver: Box<ShadowLight>,
    /// The camera frame, linear.
    pub linear: Vec<[f32; 3]>,
    /// How to search.
    pub search: SunSearch,
}

/// A search done: the solver with its disks, and what it cost.
pub struct SearchDone {
    /// The solver after the search, to replace the lighting stage's.
    pub solver: Box<ShadowLight>,
    /// Directions and sizes tried.
    pub evaluations: usize,
    /// Wall time, ms.
    pub ms: f64,
}

/// The sun stage's ends of its channels: disks to trace in, their frames out, searches in,
/// searched solvers out.
pub(super) struct SunStageEnds {
    pub requests: crossbeam::channel::Receiver<Vec<Sun>>,
    pub results: crossbeam::channel::Sender<Vec<SunFrames>>,
    pub searches: crossbeam::channel::Receiver<SearchRequest>,
    pub searched: crossbeam::channel::Sender<SearchDone>,
    /// The lighting stage's end is gone ([`SunLink::gone`]).
    pub gone: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// Both ends of a sun stage's channels: the lighting stage's [`SunLink`], and the stage's own.
pub(super) fn sun_link() -> (SunLink, SunStageEnds) {
    let (requests, rx) = crossbeam::channel::bounded(1);
    let (tx, results) = crossbeam::channel::bounded(1);
    let (searches, search_rx) = crossbeam::channel::bounded(1);
    let (searched_tx, searched) = crossbeam::channel::bounded(1);
    let gone = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    (
        SunLink {
            requests,
            results,
            searches,
            searched,
            gone: gone.clone(),
        },
        SunStageEnds {
            requests: rx,
            results: tx,
            searches: search_rx,
            searched: searched_tx,
            gone,
        },
    )
}

/// One update of the light from shadows with its suns searched in the background: a search that
/// came back replaces the solver; the frame is solved with the disks found so far (the dome alone
/// before the first search); a search that is due goes to the sun stage unless one is running.
/// `searching` says whether a search is running in the sun stage.
fn estimate_searching_in_background(
    solver: &mut ShadowLight,
    (link, searching): (&SunLink, &mut bool),
    linear: &[[f32; 3]],
    search: &SunSearch,
) -> ShadowEstimate {
    let mut evaluations = 0;
    if let Ok(done) = link.searched.try_recv() {
        *solver = *done.solver;
        *searching = false;
        evaluations = done.evaluations;
        tracing::info!(
            "searched the shadows for suns in {:.2} s: {} kept",
            done.ms / 1e3,
            solver.found_suns().len()
        );
    }
    let (mut est, wanted) = solver.estimate_between_searches(linear, search);
    est.sun_evaluations = evaluations;
    if wanted && !*searching {
        let request = SearchRequest {
            solver: Box::new(solver.clone()),
            linear: linear.to_vec(),
            search: *search,
        };
        *searching = link.searches.try_send(request).is_ok();
    }
    est
}

/// An update's light: the choice of sources, the probe pixels left out, and the sources blended as
/// disks of their own (index into the stage's sun frames, radiance now).
struct UpdateLight {
    choice: Choice,
    invalid: u64,
    suns: Vec<(usize, Vec3)>,
    /// With `[near]`: each patch's radiance.
    near: Vec<Vec3>,
}

/// What a stage keeps of the sun between updates: the frames traced last, whether a trace is
/// pending, and the link to the background stage that traces (none: trace on this thread).
#[derive(Default)]
struct SunState {
    frames: Vec<SunFrames>,
    pending: bool,
    /// A search for suns in the shadows is running in the sun stage.
    searching: bool,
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

/// Which of the stage's frames serve each of `disks` ([`SunLight::usable`]), after taking what
/// the background stage traced and asking for (or, without one, tracing here) frames for disks
/// that none serves afresh.
fn frames_for(light: &SunLight<'_>, sun: &mut SunState, disks: &[Sun]) -> Vec<Option<usize>> {
    take_traced(sun);
    if !light.fresh(&sun.frames, disks) {
        match &sun.link {
            Some(link) => {
                if !sun.pending && link.requests.try_send(disks.to_vec()).is_ok() {
                    sun.pending = true;
                }
            }
            None => {
                sun.frames = light.tracer.trace(disks);
                sun.traces += 1;
            }
        }
    }
    light.usable(&sun.frames, disks)
}

/// Add disk `d`'s light to the cell of `dome` it is in: `L Ω_d / Ω_cell` (its energy kept).
fn deposit(dome: &crate::dome::Dome, d: &Sun, radiance: &mut [Vec3]) {
    if let Some(c) = dome.cell_of_f64(d.direction) {
        let c = c as usize;
        if let (Some(r), Some(cell)) = (radiance.get_mut(c), dome.cells().get(c)) {
            *r += d.radiance.as_vec3() * (d.solid_angle() / cell.solid_angle) as f32;
        }
    }
}

/// Install what the background stage traced since the last update (every update, sources or
/// not: the stage waits on its one-slot channel until its frames are taken).
fn take_traced(sun: &mut SunState) {
    if let Some(link) = &sun.link {
        while let Ok(frames) = link.results.try_recv() {
            sun.frames = frames;
            sun.pending = false;
            sun.traces += 1;
        }
    }
}

/// The frames of `suns` (indices into `frames`), each with its radiance now.
fn sources<'f>(frames: &'f [SunFrames], suns: &[(usize, Vec3)]) -> Vec<(&'f SunFrames, Vec3)> {
    suns.iter().map(|&(k, l)| (&frames[k], l)).collect()
}

impl UpdateState {
    /// What the light filter did so far.
    pub fn filter_report(&self) -> crate::probe::filter::LightFilterReport {
        self.filter.report()
    }

    /// The stage's light-from-shadows solver (its observation grows with a sun's edge pixels).
    pub fn shadow_light(&self) -> Option<&ShadowLight> {
        self.shadows.as_ref()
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
    /// the probe's light, the plain CPU blend, the bundle's object, and nothing else — no light
    /// filter, overlay or exposure tracking. Set those with `Method { …, ..plain }`.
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
            plan,
            model: LightModel::Pruned(crate::prune::Pruning::ErrorBudget { max_error: 0.01 }),
            light: LightInput::Probe,
            blend: Blend::Plain,
            object: Object::Bundle,
            light_filter: LightFilterSpec::OFF,
            overlay: false,
            track_exposure: false,
        }
    }
}

impl Method<'_> {
    /// The GPU path, when the blend runs there.
    pub fn gpu(&self) -> Option<&crate::gpu::GpuLighting> {
        match self.blend {
            Blend::Gpu(g) => Some(g),
            _ => None,
        }
    }

    /// The sun and lamps as sources of their own, when they are.
    pub fn sun(&self) -> Option<&SunLight<'_>> {
        match self.light {
            LightInput::ProbeWithSun(s) | LightInput::ShadowsWithSun(_, s) => Some(s),
            _ => None,
        }
    }

    /// Whether the light input is the camera's own frames (the light from shadows).
    pub fn reads_camera(&self) -> bool {
        matches!(
            self.light,
            LightInput::Shadows(_)
                | LightInput::ShadowsWithSun(..)
                | LightInput::ShadowsWithNear(..)
        )
    }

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
        let c = self.model.choose(self.bundle, self.energy, &w.radiance);
        Ok((w, c))
    }

    /// Make what the CPU blend reads faster over a run's many updates: the bundle's blocked planes
    /// ([`crate::blend::blocked::prepare`]; nothing with a GPU).
    pub fn prepare_blend(&self) {
        if self.gpu().is_none() {
            crate::blend::blocked::prepare(self.bundle);
        }
    }

    /// A [`Lighting`] whose buffers the updates write (the blend's sums, the gain map's levels,
    /// scales and object bytes) already hold this bundle's lengths, every page written once.
    ///
    /// The live run's triple buffer is made of three copies of it: built from an empty lighting,
    /// each of the first three updates wrote a buffer for the first time, and at 3840×2160
    /// (about 300 MB a buffer, allocated and faulted in during the blend) those took 272, 445
    /// and 715 ms instead of 70–90, the run's largest latencies (`docs/gpu.md`).
    pub fn presized_lighting(&self) -> Lighting {
        let mut l = Lighting::default();
        clear_to_region(&mut l.sums, self.bundle);
        let region = self.bundle.region();
        let (no, ni) = (region.object.len(), region.influence.len());
        // `resize` writes each element (an allocation from zeroed pages would not fault them in).
        l.gain.object.resize(3 * no, 0);
        l.gain.gains.resize(3 * ni, 0);
        l.gain.scales.resize(3 * ni, 0);
        l
    }

    /// The state a stage keeps between its updates.
    pub fn new_state(&self) -> UpdateState {
        UpdateState {
            temporal: match self.blend {
                Blend::Temporal(t) => Some(TemporalBlend::new(t)),
                _ => None,
            },
            shadows: match self.light {
                LightInput::Shadows(s)
                | LightInput::ShadowsWithSun(s, _)
                | LightInput::ShadowsWithNear(s, _) => Some(s.clone()),
                _ => None,
            },
            linear: Vec::new(),
            compositor: Compositor::default(),
            updates: 0,
            sun: self.sun().map(|_| SunState::default()),
            filter: LightFilter::new(self.light_filter),
            influence: Vec::new(),
            near: self.near().map(|_| NearState {
                rest: Vec::new(),
                last: Vec::new(),
                filter: LightFilter::new(self.light_filter),
                addend: crate::blend::BlendSums::default(),
            }),
        }
    }

    /// The room's near light (`[near]`), with the probe's map or the light from shadows.
    pub fn near(&self) -> Option<&NearLight> {
        match self.light {
            LightInput::ProbeWithNear(n) | LightInput::ShadowsWithNear(_, n) => Some(n),
            _ => None,
        }
    }

    /// Whether the compositor measures the camera's gain against the light without applying it:
    /// the probe's light on the CPU with `[run] camera_gain` fixed (the check that the camera
    /// still holds the radiometric calibration the probe's light is composited with). The light
    /// from shadows is solved from the camera itself, and the GPU composites without a tracker.
    pub fn measures_exposure(&self) -> bool {
        !self.track_exposure
            && self.gpu().is_none()
            && matches!(
                self.light,
                LightInput::Probe | LightInput::ProbeWithSun(_) | LightInput::ProbeWithNear(_)
            )
    }

    /// With `[run] sun`: the sources of `probe` out of the dome. Returns the choice of dome
    /// sources, the invalid pixels, and the sources to add; `None` when the frames for them are not
    /// there yet (the dome takes the whole probe).
    fn choose_with_sun(
        &self,
        light: &SunLight<'_>,
        sun: &mut SunState,
        linear: &mut Vec<[f32; 3]>,
        probe: &ProbeImage,
        filter: &mut LightFilter,
    ) -> Result<Option<UpdateLight>, PipelineError> {
        decode(probe, linear);
        let frame: &[f32] = bytemuck::cast_slice(linear);
        let found = light
            .detector
            .detect_all(frame, light.settings.max_sources, &mut sun.rest);
        take_traced(sun);
        if found.is_empty() {
            return Ok(None);
        }
        let disks: Vec<Sun> = found.iter().map(|g| g.sun).collect();
        // Each source with frames close enough comes out of the dome and is blended as its disk;
        // one without stays in the dome until its frames are traced.
        let usable = frames_for(light, sun, &disks);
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
        let suns = found
            .iter()
            .zip(&usable)
            .filter_map(|(g, k)| k.map(|k| (k, g.sun.radiance.as_vec3())))
            .collect();
        let (w, choice) = self.choose_frame(
            &crate::probe::ProbeFrame::Linear {
                width: probe.width,
                height: probe.height,
                data: &sun.rest,
            },
            Some(filter),
        )?;
        Ok(Some(UpdateLight {
            choice,
            invalid: w.invalid_pixels,
            suns,
            near: Vec::new(),
        }))
    }

    /// The light of one update and its sources chosen: from the camera frame's shadows, or from
    /// the probe frame (with `[run] sun`, its sources apart).
    fn light_of(
        &self,
        input: &ProbeImage,
        state: &mut UpdateState,
        into: &mut Lighting,
    ) -> Result<UpdateLight, PipelineError> {
        if let Some(solver) = &mut state.shadows {
            decode(input, &mut state.linear);
            let mut est = match self.sun() {
                Some(light) => {
                    let search = SunSearch::new(light.settings.max_sources, light.settings.side);
                    let background = state.sun.as_mut().and_then(|s| {
                        let SunState {
                            link, searching, ..
                        } = s;
                        link.as_ref().map(|l| (l, searching))
                    });
                    match background {
                        Some(link) => {
                            estimate_searching_in_background(solver, link, &state.linear, &search)
                        }
                        None => solver.estimate_with_suns(
                            &state.linear,
                            light.tracer.camera,
                            light.tracer.scene,
                            &search,
                        ),
                    }
                }
                None => solver.estimate(&state.linear),
            };
            // The fit of the solve itself, before the light filter smooths it over frames.
            into.fit = Some(crate::inverse::fit::scene_fit(solver, &est, &state.linear));
            state.filter.apply(&mut est.radiance);
            let mut suns = Vec::new();
            if let Some(sun) = &mut state.sun {
                take_traced(sun);
            }
            if let (Some(light), Some(sun)) = (self.sun(), &mut state.sun)
                && !est.suns.is_empty()
            {
                let usable = frames_for(light, sun, &est.suns);
                for (disk, k) in est.suns.iter().zip(usable) {
                    match k {
                        Some(k) => suns.push((k, disk.radiance.as_vec3())),
                        // Until its frames are traced, the disk's light is its cell's.
                        None => deposit(self.bundle.dome(), disk, &mut est.radiance),
                    }
                }
            }
            let near = match (self.near(), &mut state.near) {
                (Some(n), Some(ns)) => {
                    // A frame that does not determine the light keeps the last patches' light.
                    if est.extra_radiance.len() == n.groups.len() {
                        ns.last = n.per_patch(&est.extra_radiance);
                    }
                    if ns.last.len() != n.frames.len() {
                        ns.last = vec![Vec3::ZERO; n.frames.len()];
                    }
                    let mut r = ns.last.clone();
                    ns.filter.apply(&mut r);
                    r
                }
                _ => Vec::new(),
            };
            let choice = self.model.choose(self.bundle, self.energy, &est.radiance);
            into.shadow = Some(ShadowEstimate {
                radiance: Vec::new(),
                ..est
            });
            // Unusable camera pixels are the solver's business (its report), not the probe's.
            return Ok(UpdateLight {
                choice,
                invalid: 0,
                suns,
                near,
            });
        }
        if let (LightInput::ProbeWithNear(near), Some(ns)) = (self.light, &mut state.near) {
            decode(input, &mut state.linear);
            let mut radiance = near.split(bytemuck::cast_slice(&state.linear), &mut ns.rest);
            ns.filter.apply(&mut radiance);
            let (w, choice) = self.choose_frame(
                &crate::probe::ProbeFrame::Linear {
                    width: input.width,
                    height: input.height,
                    data: &ns.rest,
                },
                Some(&mut state.filter),
            )?;
            return Ok(UpdateLight {
                choice,
                invalid: w.invalid_pixels,
                suns: Vec::new(),
                near: radiance,
            });
        }
        if let (Some(light), Some(sun)) = (self.sun(), &mut state.sun)
            && let Some(l) =
                self.choose_with_sun(light, sun, &mut state.linear, input, &mut state.filter)?
        {
            return Ok(l);
        }
        let (w, choice) = self.choose_frame(&input.view(), Some(&mut state.filter))?;
        Ok(UpdateLight {
            choice,
            invalid: w.invalid_pixels,
            suns: Vec::new(),
            near: Vec::new(),
        })
    }

    /// The GPU's update: its blend (the sun's disks, which are not planes of the bundle, summed
    /// here as the CPU path adds them and handed over as an addend) and gain map.
    fn update_on_gpu(
        &self,
        gpu: &crate::gpu::GpuLighting,
        l: &UpdateLight,
        state: &mut UpdateState,
        into: &mut Lighting,
    ) -> Result<(), PipelineError> {
        let addend = match (&mut state.sun, &mut state.near, self.light) {
            (
                _,
                Some(ns),
                LightInput::ProbeWithNear(near) | LightInput::ShadowsWithNear(_, near),
            ) => {
                let a = &mut ns.addend;
                clear_to_region(a, self.bundle);
                near.add(&l.near, a);
                Some(&*a)
            }
            (Some(sun), _, _) if !l.suns.is_empty() => {
                let a = &mut sun.addend;
                clear_to_region(a, self.bundle);
                SunFrames::add_all(&sources(&sun.frames, &l.suns), a);
                Some(&*a)
            }
            _ => None,
        };
        let c = &l.choice;
        gpu.update(
            &c.weights,
            &c.report.kept,
            addend,
            None,
            self.plan,
            &mut into.gain,
        )?;
        into.kept = c.report.kept.len() + l.suns.len() + l.near.len();
        into.estimated_error = c.report.dropped_energy_fraction;
        Ok(())
    }

    /// The CPU's blend of the chosen sources into `into.sums` (filled, incremental or plain, the
    /// sun's disks added to the plain one), with the kept count and declared error.
    fn blend_on_cpu(&self, l: &UpdateLight, state: &mut UpdateState, into: &mut Lighting) {
        self.blend_dome_on_cpu(l, state, into);
        if let Some(near) = self.near() {
            near.add(&l.near, &mut into.sums);
            into.kept += l.near.len();
        }
    }

    /// [`Method::blend_on_cpu`]'s dome (and sun) part.
    fn blend_dome_on_cpu(&self, l: &UpdateLight, state: &mut UpdateState, into: &mut Lighting) {
        let c = &l.choice;
        let fill = match self.blend {
            Blend::AmbientFill(f) if self.bundle.nested().is_none() => Some(f),
            _ => None,
        };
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
                    SunFrames::add_all(&sources(&sun.frames, &l.suns), &mut into.sums);
                }
                into.kept = c.report.kept.len() + l.suns.len();
                into.estimated_error = c.report.dropped_energy_fraction;
            }
        }
    }

    /// The object's radiance of a harmonic-image object (cleared for the bundle's object).
    fn relight_object(&self, l: &UpdateLight, state: &UpdateState, into: &mut Lighting) {
        let weights = &l.choice.weights;
        match (self.object, &state.sun) {
            (Object::Harmonics(h), Some(sun)) => {
                let sources: Vec<(glam::DVec3, Vec3)> = l
                    .suns
                    .iter()
                    .map(|&(k, r)| sun.frames[k].point_source(r))
                    .collect();
                h.relight_with_sources(weights, &sources, &mut into.sums.object_radiance);
            }
            (Object::Harmonics(h), None) => h.relight_into(weights, &mut into.sums.object_radiance),
            (Object::Bundle, _) => into.sums.object_radiance.clear(),
        }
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
        let l = self.light_of(probe, state, into)?;
        if let Some(gpu) = self.gpu() {
            self.update_on_gpu(gpu, &l, state, into)?;
        } else {
            self.blend_on_cpu(&l, state, into);
            self.relight_object(&l, state, into);
            state
                .compositor
                .gain_map(self.plan, self.bundle, &into.sums, &mut into.gain)?;
            if self.measures_exposure() {
                if state.influence.is_empty() {
                    state.influence = crate::composite::exposure::influence_pixels(self.plan);
                }
                into.exposure_reference = crate::composite::exposure::reference_pixels(
                    self.plan,
                    self.bundle,
                    &into.sums,
                    &state.influence,
                );
            }
        }
        state.updates += 1;
        into.suns = l.suns.len();
        into.sun_traces = state.sun.as_ref().map_or(0, |s| s.traces);
        into.version = state.updates;
        into.probe_captured = Some(probe.captured);
        into.probe_timestamp_ns = probe.timestamp_ns;
        into.invalid_pixels = l.invalid;
        Ok(())
    }
}

/// `sums` zeroed at `bundle`'s region's sizes (an addend for the GPU's blend).
fn clear_to_region(sums: &mut crate::blend::BlendSums, bundle: &Bundle) {
    for (set, layout) in [
        (&mut sums.object, &bundle.region().object),
        (&mut sums.unshadowed, &bundle.region().influence),
        (&mut sums.shadow, &bundle.region().influence),
    ] {
        set.clear();
        set.resize(layout.len(), [0.0; 3]);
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
