//! One frame of the method on a synthetic world: sky → probe frame → weights → pruning → blend →
//! composite onto a camera frame, with an optional score against the truth renderer. The demo runs
//! it frame after frame; the accuracy tests run it on single skies.

use crate::blend::{BlendSums, tiled::blend_into};
use crate::bundle::Bundle;
use crate::calib::ProbeCalib;
use crate::color::srgb_to_linear;
use crate::composite::Compositor;
use crate::config::Pipeline;
use crate::cut::fine_variation;
use crate::env::Environment;
use crate::eval::synth::{Sensor, bracketed_hdr, expose_to_srgb8, render_probe};
use crate::eval::truth::{Quadrature, render_with, render_without_object};
use crate::light::{CutBudget, choose, every_source, sampling_dome};
use crate::probe::{ProbeFrame, ProbeSampler, ProbeWeights};
use crate::prune::{PruneReport, Pruning, cell_energy};
use glam::Vec3;
use std::time::Instant;

/// Errors of a synthetic frame.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The truth renderer's quadrature could not be built.
    #[error(transparent)]
    Dome(#[from] crate::dome::DomeError),
    /// A probe frame did not fit its calibration.
    #[error(transparent)]
    Probe(#[from] crate::probe::ProbeError),
    /// A camera frame did not fit the bundle.
    #[error(transparent)]
    Composite(#[from] crate::composite::CompositeError),
}

/// Everything that stays the same from frame to frame.
pub struct World<'a> {
    /// The pipeline (camera, scene, dome).
    pub pipeline: &'a Pipeline,
    /// The baked frames.
    pub bundle: &'a Bundle,
    /// The probe's calibration.
    pub probe: &'a ProbeCalib,
    sampler: ProbeSampler,
    energy: Vec<f64>,
    variation: Vec<f64>,
    compositor: Compositor,
    sums: BlendSums,
    /// The composite as the pipeline runs it: a gain map per lighting update, applied per frame.
    plan: crate::composite::CompositePlan,
    gain: crate::composite::GainMap,
    /// Quadrature cells of the truth renderer.
    pub truth_cells: u32,
    /// The cut's budget when the bundle is nested ([`crate::light`]).
    pub cut: CutBudget,
    /// The light from shadows instead of the probe (`relight demo --light shadows`): each frame's
    /// weights are solved from its camera frame.
    pub shadows: Option<crate::inverse::ShadowLight>,
    /// The sun and lamps as sources of their own (the pipeline's `[run] sun`): found in each
    /// probe frame, traced (again when one moved `retrace-deg`) and blended beside the dome.
    pub sun: Option<crate::sun::SunLight<'a>>,
    sun_frames: Vec<crate::sun::SunFrames>,
    /// A harmonic-image object (the pipeline's `[object] harmonics`): its pixels relit from its
    /// harmonic images with each blend's weights, as `relight run` does.
    pub harmonics: Option<crate::harmonics::ObjectHarmonics>,
}

/// What one frame produced.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The camera frame (the scene without the object, 8-bit sRGB).
    pub camera: Vec<u8>,
    /// The weights measured from the probe.
    pub weights: ProbeWeights,
    /// What the pruning kept.
    pub pruning: PruneReport,
    /// The composite with the pruned cells, 8-bit sRGB.
    pub composite: Vec<u8>,
    /// Blend time, milliseconds.
    pub blend_ms: f64,
    /// Per-frame composite time (the gain map applied; the map itself is lighting-rate work),
    /// milliseconds.
    pub composite_ms: f64,
    /// Bytes of plane data the blend read.
    pub blend_bytes: u64,
    /// With truth: the truth image with the object (8-bit), and the relative RMSE over the region of
    /// the composite with every cell and with the pruned cells.
    pub score: Option<Score>,
}

/// A frame's score against the truth renderer.
#[derive(Debug, Clone)]
pub struct Score {
    /// The truth image with the object, 8-bit sRGB at the camera's exposure.
    pub truth: Vec<u8>,
    /// Relative RMSE over the region, all cells blended.
    pub full: f64,
    /// Relative RMSE over the region, pruned cells.
    pub pruned: f64,
}

impl<'a> World<'a> {
    /// Prepare the per-calibration tables.
    pub fn new(
        pipeline: &'a Pipeline,
        bundle: &'a Bundle,
        probe: &'a ProbeCalib,
        truth_cells: u32,
    ) -> Self {
        Self {
            pipeline,
            bundle,
            probe,
            sampler: ProbeSampler::new(probe, sampling_dome(bundle)),
            energy: cell_energy(bundle),
            variation: fine_variation(bundle),
            compositor: Compositor::default(),
            plan: crate::composite::CompositePlan::new(bundle),
            gain: crate::composite::GainMap::default(),
            sums: BlendSums::default(),
            truth_cells,
            cut: CutBudget::default(),
            shadows: None,
            sun: pipeline.file.run.sun.map(|settings| crate::sun::SunLight {
                detector: crate::sun::SunDetector::new(probe, crate::sun::SunRule::default()),
                tracer: crate::sun::SunTracer {
                    camera: &pipeline.camera,
                    scene: &pipeline.scene,
                    bundle,
                    side: settings.side,
                },
                settings,
            }),
            sun_frames: Vec::new(),
            harmonics: None,
        }
    }

    /// The object's radiance from [`Self::harmonics`] for `weights`, into the sums (nothing
    /// without harmonics).
    fn relight_object(&mut self, weights: &[Vec3]) {
        self.relight_object_with(weights, &[]);
    }

    /// [`Self::relight_object`] with the sources of `[run] sun` (direction, radiance × solid
    /// angle).
    fn relight_object_with(&mut self, weights: &[Vec3], sources: &[(glam::DVec3, Vec3)]) {
        match &self.harmonics {
            Some(h) => h.relight_with_sources(weights, sources, &mut self.sums.object_radiance),
            None => self.sums.object_radiance.clear(),
        }
    }

    /// The camera frame of `env` in linear units (without the object).
    ///
    /// # Errors
    /// [`WorldError::Dome`] if the quadrature cannot be built (0 cells).
    pub fn camera_linear(
        &self,
        env: &dyn Environment,
    ) -> Result<(Quadrature, Vec<[f32; 3]>), WorldError> {
        let q = Quadrature::new(env, self.pipeline.dome.spec().domain, self.truth_cells)?;
        let img = render_without_object(&self.pipeline.camera, &self.pipeline.scene, &q);
        Ok((q, img))
    }

    /// With the sun as its own source: the sources of `probe` out of it, their frames traced here
    /// (the demo's day moves the sun every frame), each with its radiance, the frames' weight; and
    /// the probe without them, which the dome sees. Nothing without a sun or with the light from
    /// shadows.
    #[allow(clippy::type_complexity)]
    fn take_out_sources(&mut self, probe: &[f32]) -> (Vec<(usize, Vec3)>, Option<Vec<f32>>) {
        let mut suns: Vec<(usize, Vec3)> = Vec::new();
        let mut dome_probe: Option<Vec<f32>> = None;
        if let (Some(light), None) = (&self.sun, &self.shadows) {
            let mut rest = Vec::new();
            let found = light
                .detector
                .detect_all(probe, light.settings.max_sources, &mut rest);
            if !found.is_empty() {
                let disks: Vec<crate::env::Sun> = found.iter().map(|g| g.sun).collect();
                suns = blend_disks(light, &mut self.sun_frames, &disks);
                dome_probe = Some(rest);
            }
        }
        (suns, dome_probe)
    }

    /// The composite of every cell of the finest level at its own weight `r` into `composite`,
    /// and its relative RMSE against `truth` over the region.
    fn full_error(
        &mut self,
        r: &[Vec3],
        camera: &[u8],
        truth: &[[f32; 3]],
        white: f32,
        composite: &mut Vec<u8>,
    ) -> Result<f64, WorldError> {
        let (w, h) = self.pipeline.camera.size();
        let (every, all) = every_source(self.bundle, r);
        blend_into(self.bundle, &every, &all, &mut self.sums);
        self.relight_object(&every);
        self.compositor
            .gain_map(&self.plan, self.bundle, &self.sums, &mut self.gain)?;
        self.compositor
            .apply(&self.plan, &self.gain, camera, w, h, composite)?;
        Ok(region_error(self.bundle, composite, truth, white))
    }

    /// With the light from shadows: the camera frame's light in the probe's units (cells), the
    /// suns found in its shadows (with `[run] sun`; radiance in the probe's units) and those
    /// blended as disks (frames index, camera-unit radiance), their frames traced here when they
    /// moved. `None` without the light from shadows.
    #[allow(clippy::type_complexity)]
    fn light_from_shadows(
        &mut self,
        camera: &[u8],
        white: f32,
    ) -> Option<(Vec<Vec3>, Vec<crate::env::Sun>, Vec<(usize, Vec3)>)> {
        let p = self.pipeline;
        let light = self.shadows.as_mut()?;
        let linear = crate::color::decode_srgb8(camera);
        let est = match &self.sun {
            Some(s) => light.estimate_with_suns(
                &linear,
                &p.camera,
                &p.scene,
                &crate::inverse::SunSearch::new(s.settings.max_sources, s.settings.side),
            ),
            None => light.estimate(&linear),
        };
        let found: Vec<crate::env::Sun> = est
            .suns
            .iter()
            .map(|d| crate::env::Sun {
                radiance: d.radiance * f64::from(white),
                ..*d
            })
            .collect();
        let radiance = est.radiance.iter().map(|v| *v * white).collect();
        let blended = match &self.sun {
            Some(sun) if !found.is_empty() => blend_disks(sun, &mut self.sun_frames, &found),
            _ => Vec::new(),
        };
        Some((radiance, found, blended))
    }

    /// Run one frame under `env`. `white` is the camera's full-scale linear value (its exposure),
    /// `seed` the sensor noise's; with `score`, the truth renderer draws the scene with the object too.
    ///
    /// # Errors
    /// [`WorldError`] from any stage (wrong sizes cannot happen here; quadrature errors can).
    pub fn frame(
        &mut self,
        env: &dyn Environment,
        pruning: Pruning,
        white: f32,
        seed: u64,
        score: bool,
    ) -> Result<Frame, WorldError> {
        let p = self.pipeline;
        let (w, h) = p.camera.size();
        // The probe as a rig sees it: bracketed 8-bit exposures merged to HDR (sensor noise,
        // quantization and saturation included), full scale of the longest exposure at the
        // camera's white.
        let probe = bracketed_hdr(&render_probe(env, self.probe, 2), white, 0.004, seed);
        // The sun as its own source: out of the probe the dome sees.
        let (mut suns, dome_probe) = self.take_out_sources(&probe);
        let weights = self.sampler.sample(&ProbeFrame::Linear {
            width: self.probe.lens.width,
            height: self.probe.lens.height,
            data: &probe,
        })?;
        let (q, camera_linear) = self.camera_linear(env)?;
        let flat: Vec<f32> = camera_linear.iter().flatten().copied().collect();
        let camera = expose_to_srgb8(
            &flat,
            &Sensor {
                white,
                noise: 0.004,
                seed,
            },
        );
        // The light in the probe's units: the probe's radiance, or the light solved from the camera
        // frame's shadows (camera units, times the camera's full scale).
        // With `[run] sun` the light from shadows finds the suns in them, solved as disks.
        let (radiance, shadow_suns) = match self.light_from_shadows(&camera, white) {
            Some((r, found, blended)) => {
                suns = blended;
                (r, found)
            }
            None => (weights.radiance.clone(), Vec::new()),
        };
        // Blend weights in camera units: radiance divided by the camera's full scale (every
        // source's blend, the bundle's best, from the whole probe; the disks found in the
        // shadows in their cells).
        let mut r: Vec<Vec3> = radiance.iter().map(|v| *v / white).collect();
        for d in &shadow_suns {
            if let Some(c) = self.bundle.dome().cell_of_f64(d.direction) {
                let c = c as usize;
                let cell = self.bundle.dome().cells()[c].solid_angle;
                r[c] += d.radiance.as_vec3() / white * (d.solid_angle() / cell) as f32;
            }
        }
        // With the sun as its own source the dome sees the probe without it.
        let radiance = match &dome_probe {
            Some(rest) => {
                self.sampler
                    .sample(&ProbeFrame::Linear {
                        width: self.probe.lens.width,
                        height: self.probe.lens.height,
                        data: rest,
                    })?
                    .radiance
            }
            None => radiance,
        };
        // Rules see the probe's own units (absolute thresholds are in them); weights are linear in r.
        let mut chosen = choose(
            self.bundle,
            &self.energy,
            &self.variation,
            pruning,
            self.cut,
            &radiance,
        );
        for v in &mut chosen.weights {
            *v /= white;
        }
        let pruned = chosen.report;
        let truth = score.then(|| render_with(&p.camera, &p.scene, &q, &|_| {}).with_object);
        let mut composite = Vec::new();
        let full_error = match &truth {
            Some(truth) => Some(self.full_error(&r, &camera, truth, white, &mut composite)?),
            None => None,
        };
        let t0 = Instant::now();
        let blend_bytes = blend_into(self.bundle, &chosen.weights, &pruned.kept, &mut self.sums);
        let add: Vec<(&crate::sun::SunFrames, Vec3)> = suns
            .iter()
            .map(|&(k, l)| (&self.sun_frames[k], l / white))
            .collect();
        crate::sun::SunFrames::add_all(&add, &mut self.sums);
        let sources: Vec<(glam::DVec3, Vec3)> =
            add.iter().map(|(f, l)| f.point_source(*l)).collect();
        self.relight_object_with(&chosen.weights, &sources);
        let t1 = Instant::now();
        // As the pipeline does it: the gain map at lighting rate (not counted as the per-frame
        // composite), then the per-frame composite.
        self.compositor
            .gain_map(&self.plan, self.bundle, &self.sums, &mut self.gain)?;
        let t1g = Instant::now();
        self.compositor
            .apply(&self.plan, &self.gain, &camera, w, h, &mut composite)?;
        let t2 = Instant::now();
        let score = match (truth, full_error) {
            (Some(t), Some(full)) => {
                let pruned_error = region_error(self.bundle, &composite, &t, white);
                let tflat: Vec<f32> = t.iter().flatten().copied().collect();
                Some(Score {
                    truth: expose_to_srgb8(
                        &tflat,
                        &Sensor {
                            white,
                            noise: 0.0,
                            seed: 0,
                        },
                    ),
                    full,
                    pruned: pruned_error,
                })
            }
            _ => None,
        };
        Ok(Frame {
            camera,
            weights,
            pruning: pruned,
            composite,
            blend_ms: (t1 - t0).as_secs_f64() * 1e3,
            composite_ms: (t2 - t1g).as_secs_f64() * 1e3,
            blend_bytes,
            score,
        })
    }
}

/// Each of `disks` with its frames (traced here when they moved: the demo's day moves the sun
/// every frame, so every source has its own) and its radiance, the frames' weight.
fn blend_disks(
    light: &crate::sun::SunLight<'_>,
    frames: &mut Vec<crate::sun::SunFrames>,
    disks: &[crate::env::Sun],
) -> Vec<(usize, Vec3)> {
    if !light.fresh(frames, disks) {
        *frames = light.tracer.trace(disks);
    }
    light
        .usable(frames, disks)
        .into_iter()
        .zip(disks)
        .map(|(k, d)| (k.expect("frames for every source"), d.radiance.as_vec3()))
        .collect()
}

/// Relative RMSE over the region (object and influence pixels, all channels) of an 8-bit composite
/// against truth radiance, both in the camera's linear units (`truth / white`, clipped to the sensor's
/// range as the camera would clip it).
pub fn region_error(bundle: &Bundle, composite: &[u8], truth: &[[f32; 3]], white: f32) -> f64 {
    let region = bundle.region();
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for &p in region.object.pixels.iter().chain(&region.influence.pixels) {
        for c in 0..3 {
            let a = f64::from(srgb_to_linear(
                f32::from(composite[3 * p as usize + c]) / 255.0,
            ));
            let b = f64::from((truth[p as usize][c] / white).clamp(0.0, 1.0));
            num += (a - b).powi(2);
            den += b * b;
        }
    }
    (num / den.max(1e-30)).sqrt()
}

/// The `q` quantile of the green channel of linear pixels (for choosing an exposure).
pub fn percentile_green(px: &[[f32; 3]], q: f64) -> f32 {
    let mut g: Vec<f32> = px.iter().map(|p| p[1]).filter(|v| *v > 0.0).collect();
    if g.is_empty() {
        return 1.0;
    }
    g.sort_by(f32::total_cmp);
    g[((g.len() - 1) as f64 * q) as usize]
}
