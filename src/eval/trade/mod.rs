//! The speed/accuracy trade of light models, measured on one run (`relight bench trade`).
//!
//! For one sky: the probe frame is rendered and merged from bracketed exposures once; each method
//! then turns it into a blend, timed (median of repeats: choosing the sources + the blend, the part
//! that differs between methods; sampling the probe is the same for all), and the blend is scored
//! against the truth renderer ([`crate::eval::accuracy`]) and against the exact blend of its own bundle
//! (relative L1, the quantity pruning and the cut declare a bound for).
//!
//! Methods:
//! - `uniform` — every cell of a flat dome (100 … 6400 cells);
//! - `threshold` — the paper's rule on the 400-cell dome, cells under a fraction of the brightest dropped;
//! - `error-budget` — the fewest 400-dome cells whose dropped contribution is under a budget;
//! - `ambient` — error-budget pruning plus the ambient fill of the dropped cells;
//! - `cut` — the adaptive cut of a nested dome (coarse cells + the fine cells that matter) under a
//!   budget in frames;
//! - `cut-error` — the same under a budget in estimated error;
//! - `cut-regions` — the cut of a nested bundle whose fine level was baked only where a sun or a
//!   lamp can be (`[bake] fine_where`: a year's sun path, the room's lamps), under a frame budget;
//! - `sun` — the sun as its own source ([`crate::sun`]): found in the probe, taken out of the
//!   400-cell dome (pruned to an error budget), its disk traced for the measured direction and
//!   size, blended with its measured radiance;
//! - `cut+sun` — the same beside the cut of the nested bundle, under a frame budget;
//! - `harmonics` — the 400-cell bundle's planes projected on the harmonics of band `B`
//!   ([`crate::harmonics::HarmonicFrames`]): `B²` dense frames blended with the light's SH
//!   coefficients (paper §4's transport representation), parameter `B`.
//!
//! The disk's frames are traced once per sky and bundle, the background stage's cost (`sun_ms`);
//! an update's time is choosing and blending, the sun's frames added.

pub mod plot;
pub mod variants;

use crate::blend::{BlendSums, ambient::AmbientFill, tiled::blend_into};
use crate::bundle::Bundle;
use crate::calib::ProbeCalib;
use crate::eval::accuracy::{Accuracy, accuracy, relative_l1};
use crate::eval::synth::FrameNoise;
use crate::eval::truth::TruthImages;
use crate::light::{CutBudget, choose, every_source};
use crate::probe::{ProbeFrame, ProbeSampler};
use crate::prune::{Pruning, cell_energy};
use crate::scene::{Camera, Scene};
use crate::sun::{SunDetector, SunFrames, SunRule, SunSettings, SunTracer};
use glam::Vec3;
use serde::Serialize;
use std::time::Instant;

/// One way of modelling the light, with its parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LightModel {
    /// Every cell of the uniform dome of this many cells.
    Uniform(u32),
    /// The paper's threshold, relative to the brightest cell, on the 400-cell dome.
    Threshold(f64),
    /// Error-budget pruning on the 400-cell dome.
    ErrorBudget(f64),
    /// Error-budget pruning plus ambient fill on the 400-cell dome.
    Ambient(f64),
    /// The adaptive cut under a budget of this many frames.
    Cut(usize),
    /// The adaptive cut under a budget in estimated error.
    CutError(f64),
    /// The cut of the bundle whose fine level is kept only in some regions, under a frame budget.
    CutRegions(usize),
    /// The sun as its own source beside error-budget pruning of the 400-cell dome.
    Sun(f64),
    /// The sun as its own source beside the cut under a frame budget.
    CutSun(usize),
    /// Harmonic images of this band projected from the 400-cell bundle.
    Harmonics(u32),
}

impl LightModel {
    /// The method's family name, as the CSV, JSON and plot name it.
    pub fn name(&self) -> &'static str {
        match self {
            LightModel::Uniform(_) => "uniform",
            LightModel::Threshold(_) => "threshold",
            LightModel::ErrorBudget(_) => "error-budget",
            LightModel::Ambient(_) => "ambient",
            LightModel::Cut(_) => "cut",
            LightModel::CutError(_) => "cut-error",
            LightModel::CutRegions(_) => "cut-regions",
            LightModel::Sun(_) => "sun",
            LightModel::CutSun(_) => "cut+sun",
            LightModel::Harmonics(_) => "harmonics",
        }
    }

    /// The parameter as a number (cells, threshold, budget or frames).
    pub fn parameter(&self) -> f64 {
        match *self {
            LightModel::Uniform(n) | LightModel::Harmonics(n) => f64::from(n),
            LightModel::Threshold(t) => t,
            LightModel::ErrorBudget(e)
            | LightModel::Ambient(e)
            | LightModel::CutError(e)
            | LightModel::Sun(e) => e,
            LightModel::Cut(f) | LightModel::CutRegions(f) | LightModel::CutSun(f) => f as f64,
        }
    }

    /// Every method the full bench runs: uniform domes of 100–6400 cells, pruning of the 400-cell
    /// dome, and the cut at 100–800 frames and at two error budgets.
    pub fn full_set() -> Vec<LightModel> {
        let mut m: Vec<LightModel> = UNIFORM_CELLS
            .iter()
            .map(|&n| LightModel::Uniform(n))
            .collect();
        m.extend([0.0005, 0.002, 0.01].map(LightModel::Threshold));
        m.extend([0.005, 0.02, 0.05].map(LightModel::ErrorBudget));
        m.extend([0.02, 0.05, 0.2].map(LightModel::Ambient));
        m.extend([100, 150, 200, 300, 400, 600, 800].map(LightModel::Cut));
        m.extend([0.01, 0.03].map(LightModel::CutError));
        m.extend([200, 400].map(LightModel::CutRegions));
        m.extend([0.02, 0.05].map(LightModel::Sun));
        m.extend([100, 200, 400].map(LightModel::CutSun));
        m.extend([2, 4, 8, 12, 16].map(LightModel::Harmonics));
        m
    }

    /// The reduced set of `--quick`: no 6400-cell uniform dome, fewer budgets.
    pub fn quick_set() -> Vec<LightModel> {
        vec![
            LightModel::Uniform(100),
            LightModel::Uniform(400),
            LightModel::Uniform(1600),
            LightModel::Threshold(0.002),
            LightModel::ErrorBudget(0.02),
            LightModel::Ambient(0.05),
            LightModel::Cut(100),
            LightModel::Cut(200),
            LightModel::Cut(400),
            LightModel::CutError(0.02),
            LightModel::CutRegions(400),
            LightModel::Sun(0.02),
            LightModel::CutSun(200),
            LightModel::Harmonics(4),
            LightModel::Harmonics(8),
        ]
    }
}

/// Cells of the uniform domes the full bench compares.
pub const UNIFORM_CELLS: [u32; 4] = [100, 400, 1600, 6400];

/// The dome the pruning methods prune.
pub const PRUNED_CELLS: u32 = 400;

/// One measured row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The sky's name.
    pub sky: String,
    /// The method's family ([`LightModel::name`]).
    pub method: String,
    /// Its parameter ([`LightModel::parameter`]).
    pub parameter: f64,
    /// Sources of the bundle it blends from (a nested bundle: coarse + fine).
    pub sources: usize,
    /// Frames blended.
    pub frames: usize,
    /// Median milliseconds per lighting update (choosing the sources + blending them).
    pub ms: f64,
    /// Plane bytes read per update.
    pub bytes: u64,
    /// Relative RMSE of object radiance against the truth.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the shadow ratio over the shadowed ground against the truth.
    pub rel_rmse_shadow: f64,
    /// Largest shadow-ratio error.
    pub max_shadow_error: f64,
    /// The error bound the method declares (pruning's dropped fraction, the cut's estimate).
    pub declared_error: Option<f64>,
    /// Relative L1 error against the exact blend of the same bundle (what the bound bounds).
    pub measured_l1: Option<f64>,
    /// Diffuse bounces baked into the bundle's frames (0: direct light only).
    pub bounces: u32,
    /// Milliseconds to trace the sun's frames for this sky (a background stage's cost, once per
    /// sun position), for the methods with a sun of its own.
    pub sun_ms: Option<f64>,
    /// Small sources those methods took out of the dome and traced (0: none dominates, and the
    /// method is its dome alone).
    pub suns: Option<usize>,
    /// Flicker without a light filter: over [`FLICKER_FRAMES`] probe frames of the sky, each with
    /// the stated sensor's noise drawn anew ([`FrameNoise::apply_bracketed`]), the relative
    /// standard deviation, %, of the shadow ratio's mean over the shadowed ground (ratio below
    /// 0.95 in the noise-free update).
    pub flicker_shadow_pct: f64,
    /// The same of the object's mean luminance.
    pub flicker_object_pct: f64,
}

impl Row {
    /// Whether the measured error is within the declared bound (true when nothing is declared).
    /// `slack` covers the f16 rounding of stored frames.
    pub fn bound_held(&self, slack: f64) -> bool {
        match (self.declared_error, self.measured_l1) {
            (Some(d), Some(m)) => m <= d + slack,
            _ => true,
        }
    }
}

/// The bundles one run compares: uniform domes by cell count, and one nested bundle.
pub struct Bundles {
    /// `(cells, bundle)` for each uniform dome.
    pub uniform: Vec<(u32, Bundle)>,
    /// The nested bundle of the cut (coarse cells, then fine cells).
    pub nested: Bundle,
    /// The same with the fine level kept only in some regions (`[bake] fine_where`), if baked.
    pub regions: Option<Bundle>,
}

/// A sky prepared for scoring: its truth images and its probe frame (linear HDR).
pub struct Sky {
    /// Name.
    pub name: String,
    /// Truth images with and without the object.
    pub truth: TruthImages,
    /// The probe frame, linear RGB, merged from bracketed 8-bit exposures.
    pub probe: Vec<f32>,
    /// The linear value at the full scale of the probe's longest exposure (its sensor noise is
    /// relative to it).
    pub white: f32,
}

/// What a method makes of a probe frame for [`Trade::flicker`]: the dome's radiance, and its
/// sun sources' frames and radiance (none: no source of its own this frame).
type FlickerLight = (Vec<Vec3>, Option<(Vec<SunFrames>, Vec<Vec3>)>);

/// Noisy probe frames per method for [`Row::flicker_shadow_pct`].
pub const FLICKER_FRAMES: u64 = 16;

/// Per-bundle tables that stay the same across skies.
struct Prepared<'a> {
    bundle: &'a Bundle,
    energy: Vec<f64>,
    variation: Vec<f64>,
    sampler: ProbeSampler,
    fill: Option<AmbientFill>,
}

/// Runs methods on skies, reusing the per-bundle tables.
pub struct Trade<'a> {
    probe: &'a ProbeCalib,
    uniform: Vec<(u32, Prepared<'a>)>,
    nested: Prepared<'a>,
    regions: Option<Prepared<'a>>,
    repeats: usize,
    sun: Option<SunSetup<'a>>,
    /// The stated sensor's noise, for [`Row::flicker_shadow_pct`] (its table built once).
    noise: FrameNoise,
    /// The 400-cell bundle's harmonic images, per band of the `harmonics` methods.
    harmonics: Vec<crate::harmonics::HarmonicFrames>,
}

/// What the methods with a sun of their own need: the scene to trace the disk in, and
/// `[run] sun`'s defaults (up to 8 sources; 16² = 256 directions per disk, a penumbra in 16
/// steps, finer than the truth renderer's 8).
struct SunSetup<'a> {
    camera: &'a Camera,
    scene: &'a Scene,
    detector: SunDetector,
    settings: SunSettings,
}

impl<'a> Trade<'a> {
    /// Prepare the tables of `bundles` for probes calibrated by `probe`; each timing is the median
    /// of `repeats` runs.
    ///
    /// # Panics
    /// If the nested bundle is not nested.
    pub fn new(bundles: &'a Bundles, probe: &'a ProbeCalib, repeats: usize) -> Self {
        let prep = |b: &'a Bundle, dome: &crate::dome::Dome, fill: bool| Prepared {
            // Timed as a run blends: the planes blocked (`blend::blocked`).
            bundle: {
                crate::blend::blocked::prepare(b);
                b
            },
            energy: cell_energy(b),
            variation: crate::cut::fine_variation(b),
            sampler: ProbeSampler::new(probe, dome),
            fill: fill.then(|| AmbientFill::new(b)),
        };
        let nd = bundles.nested.nested().expect("a nested bundle");
        Self {
            probe,
            uniform: bundles
                .uniform
                .iter()
                .map(|(n, b)| (*n, prep(b, b.dome(), *n == PRUNED_CELLS)))
                .collect(),
            nested: prep(&bundles.nested, nd.fine(), false),
            regions: bundles.regions.as_ref().map(|b| {
                let nd = b.nested().expect("a nested bundle");
                prep(b, nd.fine(), false)
            }),
            repeats: repeats.max(1),
            sun: None,
            noise: FrameNoise::new(1.0),
            harmonics: Vec::new(),
        }
    }

    /// Project the 400-cell bundle on the harmonics of each band of the `harmonics` methods in
    /// `methods` (once: they stay the same across skies). `progress` is told each band.
    pub fn with_harmonics(mut self, methods: &[LightModel], progress: impl Fn(u32)) -> Self {
        let Some(prep) = self.uniform_of(PRUNED_CELLS) else {
            return self;
        };
        let b = prep.bundle;
        if b.channels() != 1 {
            // RGB transport (bounces): projected one plane per cell only.
            return self;
        }
        for m in methods {
            if let LightModel::Harmonics(band) = *m {
                if self.harmonics.iter().any(|h| h.band() == band) {
                    continue;
                }
                progress(band);
                let cells = crate::harmonics::CellHarmonics::new(b.dome(), band, 8);
                self.harmonics
                    .push(crate::harmonics::HarmonicFrames::project(b, cells));
            }
        }
        self
    }

    /// Also run the methods with a sun of their own (`sun`, `cut+sun`), tracing its disk in
    /// `scene` as `camera` sees it.
    pub fn with_sun(mut self, camera: &'a Camera, scene: &'a Scene) -> Self {
        self.sun = Some(SunSetup {
            camera,
            scene,
            detector: SunDetector::new(self.probe, SunRule::default()),
            settings: SunSettings::default(),
        });
        self
    }

    /// The suns or lamps the methods with a sun of their own find in `sky`'s probe (none: no
    /// such methods prepared, or no dominant small source in the sky).
    pub fn sightings(&self, sky: &Sky) -> Vec<crate::sun::SunSighting> {
        self.sun
            .as_ref()
            .map(|s| {
                s.detector
                    .detect_all(&sky.probe, s.settings.max_sources, &mut Vec::new())
            })
            .unwrap_or_default()
    }

    /// Run `methods` on `sky`; methods whose bundle is missing are skipped. Under a sky with no
    /// dominant small source the methods with a sun of their own are their dome alone.
    ///
    /// # Errors
    /// A [`crate::probe::ProbeError`] if the probe frame does not fit the calibration.
    pub fn run(
        &self,
        sky: &Sky,
        methods: &[LightModel],
        mut progress: impl FnMut(&Row),
    ) -> Result<Vec<Row>, crate::probe::ProbeError> {
        let frame = ProbeFrame::Linear {
            width: self.probe.lens.width,
            height: self.probe.lens.height,
            data: &sky.probe,
        };
        let mut rows = Vec::new();
        // The suns (or lamps), found once per sky, and their frames traced once per bundle.
        let mut without_sun = Vec::new();
        let sightings = match &self.sun {
            Some(s) => s
                .detector
                .detect_all(&sky.probe, s.settings.max_sources, &mut without_sun),
            None => Vec::new(),
        };
        let disks: Vec<crate::env::Sun> = sightings.iter().map(|g| g.sun).collect();
        let mut traced: Vec<(&Bundle, Vec<SunFrames>, f64)> = Vec::new();
        for &m in methods {
            let with_sun = matches!(m, LightModel::Sun(_) | LightModel::CutSun(_));
            let prep = match m {
                LightModel::Uniform(n) => self.uniform_of(n),
                LightModel::Threshold(_)
                | LightModel::ErrorBudget(_)
                | LightModel::Ambient(_)
                | LightModel::Sun(_) => self.uniform_of(PRUNED_CELLS),
                // Not projected (see `with_harmonics`): skipped.
                LightModel::Harmonics(band) => self
                    .uniform_of(PRUNED_CELLS)
                    .filter(|_| self.harmonics.iter().any(|h| h.band() == band)),
                LightModel::Cut(_) | LightModel::CutError(_) | LightModel::CutSun(_) => {
                    Some(&self.nested)
                }
                LightModel::CutRegions(_) => self.regions.as_ref(),
            };
            let Some(prep) = prep else { continue };
            let row = match (with_sun, &self.sun) {
                (false, _) => {
                    let r = prep.sampler.sample(&frame)?.radiance;
                    let mut row = self.measure(sky, prep, m, &r, None);
                    let light = |probe: &[f32]| -> Result<FlickerLight, crate::probe::ProbeError> {
                        let f = ProbeFrame::Linear {
                            width: self.probe.lens.width,
                            height: self.probe.lens.height,
                            data: probe,
                        };
                        Ok((prep.sampler.sample(&f)?.radiance, None))
                    };
                    (row.flicker_shadow_pct, row.flicker_object_pct) =
                        self.flicker(sky, prep, m, &light)?;
                    row
                }
                (true, Some(setup)) => {
                    let key = prep.bundle;
                    if !traced.iter().any(|t| std::ptr::eq(t.0, key)) {
                        let t0 = Instant::now();
                        let f = SunTracer {
                            camera: setup.camera,
                            scene: setup.scene,
                            bundle: prep.bundle,
                            side: setup.settings.side,
                        }
                        .trace(&disks);
                        traced.push((key, f, t0.elapsed().as_secs_f64() * 1e3));
                    }
                    let (_, f, ms) = traced
                        .iter()
                        .find(|t| std::ptr::eq(t.0, key))
                        .expect("traced");
                    let rest = ProbeFrame::Linear {
                        width: self.probe.lens.width,
                        height: self.probe.lens.height,
                        data: &without_sun,
                    };
                    let r = prep.sampler.sample(&rest)?.radiance;
                    let radiance: Vec<Vec3> =
                        sightings.iter().map(|g| g.sun.radiance.as_vec3()).collect();
                    let mut row = self.measure(sky, prep, m, &r, Some((f, &radiance)));
                    row.sun_ms = Some(*ms);
                    row.suns = Some(sightings.len());
                    // Each noisy frame's sources found again (their frames kept: they move
                    // by noise, not by the sun), the rest of the sky sampled.
                    let light = |probe: &[f32]| -> Result<FlickerLight, crate::probe::ProbeError> {
                        let mut rest = Vec::new();
                        let found =
                            setup
                                .detector
                                .detect_all(probe, setup.settings.max_sources, &mut rest);
                        let rest = if found.is_empty() {
                            probe.to_vec()
                        } else {
                            rest
                        };
                        let r = prep
                            .sampler
                            .sample(&ProbeFrame::Linear {
                                width: self.probe.lens.width,
                                height: self.probe.lens.height,
                                data: &rest,
                            })?
                            .radiance;
                        let radiance: Vec<Vec3> =
                            found.iter().map(|g| g.sun.radiance.as_vec3()).collect();
                        Ok((r, (found.len() == f.len()).then(|| (f.clone(), radiance))))
                    };
                    (row.flicker_shadow_pct, row.flicker_object_pct) =
                        self.flicker(sky, prep, m, &light)?;
                    row
                }
                // No scene to trace a sun in: the method cannot run.
                (true, None) => continue,
            };
            progress(&row);
            rows.push(row);
        }
        Ok(rows)
    }

    fn uniform_of(&self, cells: u32) -> Option<&Prepared<'a>> {
        self.uniform
            .iter()
            .find(|(n, _)| *n == cells)
            .map(|(_, p)| p)
    }

    fn measure(
        &self,
        sky: &Sky,
        prep: &Prepared<'_>,
        m: LightModel,
        r: &[Vec3],
        sun: Option<(&[SunFrames], &[Vec3])>,
    ) -> Row {
        let b = prep.bundle;
        let mut sums = BlendSums::default();
        let mut exact = BlendSums::default();
        let mut times = Vec::with_capacity(self.repeats);
        let mut last = None;
        for _ in 0..self.repeats {
            let t0 = Instant::now();
            let mut out = self.update(prep, m, r, &mut sums);
            if let Some((f, l)) = sun {
                let add: Vec<(&SunFrames, Vec3)> = f.iter().zip(l.iter().copied()).collect();
                SunFrames::add_all(&add, &mut sums);
                out.0 += add.len();
            }
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            last = Some(out);
        }
        let (frames, bytes, declared) = last.expect("at least one repeat");
        // The exact blend of this bundle: every source of its finest level.
        let (exact_w, exact_kept) = every_source(b, r);
        blend_into(b, &exact_w, &exact_kept, &mut exact);
        let Accuracy {
            rel_rmse_object,
            rel_rmse_shadow,
            max_shadow_error,
            ..
        } = accuracy(b, &sums, &sky.truth);
        times.sort_by(f64::total_cmp);
        Row {
            sky: sky.name.clone(),
            method: m.name().into(),
            parameter: m.parameter(),
            sources: b.sources(),
            frames,
            ms: times[times.len() / 2],
            bytes,
            rel_rmse_object,
            rel_rmse_shadow,
            max_shadow_error,
            // Against the dome alone the sun's light is not in the exact blend of the bundle:
            // no bound is declared for it.
            declared_error: declared.filter(|_| sun.is_none()),
            measured_l1: declared
                .filter(|_| sun.is_none())
                .map(|_| relative_l1(&exact, &sums)),
            // The bake is direct light only (issue 13 adds `[bake] bounces`).
            bounces: 0,
            sun_ms: None,
            suns: None,
            flicker_shadow_pct: 0.0,
            flicker_object_pct: 0.0,
        }
    }

    /// [`Row::flicker_shadow_pct`] and [`Row::flicker_object_pct`] of method `m`: `light` turns a
    /// probe frame into the method's radiance and its sun sources (frames, radiance).
    fn flicker(
        &self,
        sky: &Sky,
        prep: &Prepared<'_>,
        m: LightModel,
        light: &dyn Fn(&[f32]) -> Result<FlickerLight, crate::probe::ProbeError>,
    ) -> Result<(f64, f64), crate::probe::ProbeError> {
        let b = prep.bundle;
        let mut sums = BlendSums::default();
        let frame = |probe: &[f32], sums: &mut BlendSums| {
            let (r, suns) = light(probe)?;
            self.update(prep, m, &r, sums);
            if let Some((f, l)) = suns {
                let add: Vec<(&SunFrames, Vec3)> = f.iter().zip(l).collect();
                SunFrames::add_all(&add, sums);
            }
            Ok::<(), crate::probe::ProbeError>(())
        };
        frame(&sky.probe, &mut sums)?;
        let ratio = |sums: &BlendSums, k: usize| {
            let (d, s) = (
                crate::color::luminance(Vec3::from(sums.shadow[k])),
                crate::color::luminance(Vec3::from(sums.unshadowed[k])),
            );
            crate::composite::shadow_ratio(d, s)
        };
        let shadowed: Vec<usize> = (0..sums.unshadowed.len())
            .filter(|&k| ratio(&sums, k) < 0.95)
            .collect();
        let (mut shadow, mut object) = (Vec::new(), Vec::new());
        let mut noisy = sky.probe.clone();
        for seed in 0..FLICKER_FRAMES {
            noisy
                .iter_mut()
                .zip(&sky.probe)
                .for_each(|(n, &v)| *n = v / sky.white);
            self.noise.apply_bracketed(&mut noisy, seed);
            noisy.iter_mut().for_each(|n| *n *= sky.white);
            frame(&noisy, &mut sums)?;
            let mean = |v: &mut Vec<f64>, xs: &mut dyn Iterator<Item = f64>, n: usize| {
                v.push(xs.sum::<f64>() / n.max(1) as f64)
            };
            mean(
                &mut shadow,
                &mut shadowed.iter().map(|&k| f64::from(ratio(&sums, k))),
                shadowed.len(),
            );
            mean(
                &mut object,
                &mut sums.object.iter().enumerate().map(|(k, o)| {
                    f64::from(crate::color::luminance(
                        Vec3::from(b.albedo(false, k)) * Vec3::from(*o),
                    ))
                }),
                sums.object.len(),
            );
        }
        let relative = |v: &[f64]| {
            let n = v.len() as f64;
            let m = v.iter().sum::<f64>() / n;
            let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
            if m > 0.0 { 100.0 * var.sqrt() / m } else { 0.0 }
        };
        Ok((relative(&shadow), relative(&object)))
    }

    /// One lighting update: choose the sources and blend them. Returns frames, bytes, declared bound.
    fn update(
        &self,
        prep: &Prepared<'_>,
        m: LightModel,
        r: &[Vec3],
        sums: &mut BlendSums,
    ) -> (usize, u64, Option<f64>) {
        let b = prep.bundle;
        match m {
            LightModel::Uniform(_) => {
                let all: Vec<u32> = (0..r.len() as u32).collect();
                (r.len(), blend_into(b, r, &all, sums), None)
            }
            LightModel::Threshold(t) => self.chosen(
                prep,
                r,
                Pruning::Threshold {
                    absolute: 0.0,
                    relative: t as f32,
                },
                CutBudget::default(),
                sums,
            ),
            LightModel::ErrorBudget(e) => self.chosen(
                prep,
                r,
                Pruning::ErrorBudget { max_error: e },
                CutBudget::default(),
                sums,
            ),
            LightModel::Ambient(e) => {
                let p = Pruning::ErrorBudget { max_error: e }.apply(r, &prep.energy);
                let fill = prep
                    .fill
                    .as_ref()
                    .expect("fill prepared for the pruned dome");
                let (bytes, mean) = fill.blend(b, r, &prep.energy, &p.kept, sums);
                (
                    p.kept.len() + 1,
                    bytes + AmbientFill::unit_bytes(b),
                    Some(AmbientFill::bound(r, &prep.energy, &p.kept, mean)),
                )
            }
            LightModel::Sun(e) => self.chosen(
                prep,
                r,
                Pruning::ErrorBudget { max_error: e },
                CutBudget::default(),
                sums,
            ),
            LightModel::Cut(frames)
            | LightModel::CutRegions(frames)
            | LightModel::CutSun(frames) => {
                self.chosen(prep, r, Pruning::None, CutBudget::Frames(frames), sums)
            }
            LightModel::CutError(e) => {
                self.chosen(prep, r, Pruning::None, CutBudget::MaxError(e), sums)
            }
            LightModel::Harmonics(band) => {
                let h = self
                    .harmonics
                    .iter()
                    .find(|h| h.band() == band)
                    .expect("projected by with_harmonics");
                let bytes = h.blend_into(r, sums);
                (crate::harmonics::harmonic_count(band), bytes, None)
            }
        }
    }

    /// The runtime's own choice ([`choose`]: pruning of a flat bundle, the cut of a nested one),
    /// blended: what `relight run` does for the same light model.
    fn chosen(
        &self,
        prep: &Prepared<'_>,
        r: &[Vec3],
        pruning: Pruning,
        budget: CutBudget,
        sums: &mut BlendSums,
    ) -> (usize, u64, Option<f64>) {
        let c = choose(
            prep.bundle,
            &prep.energy,
            &prep.variation,
            pruning,
            budget,
            r,
        );
        let bytes = blend_into(prep.bundle, &c.weights, &c.report.kept, sums);
        (c.frames, bytes, Some(c.report.dropped_energy_fraction))
    }
}

/// Write `rows` as CSV (one header line, one line per row).
///
/// # Errors
/// The writer's I/O or encoding error.
pub fn write_csv<W: std::io::Write>(out: W, rows: &[Row]) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_writer(out);
    for r in rows {
        w.serialize(r)?;
    }
    w.flush()?;
    Ok(())
}
