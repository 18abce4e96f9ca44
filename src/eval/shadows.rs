//! The light from shadows against the probe, on known skies (`relight bench shadows`).
//!
//! For each sky the truth renderer draws the scene with and without the virtual object; the camera
//! frame is the truth without it, exposed to 8-bit sRGB with the sensor noise of the row and
//! linearized again, as a camera's frames are. The light is then
//! - `probe`: the probe frame (bracketed HDR, [`crate::eval::synth`]) sampled on the dome, or
//! - `shadows`: solved from the camera frame ([`crate::inverse`]),
//!
//! blended over every cell and scored by [`accuracy`] (object radiance and shadow ratio). With a
//! scene to trace disks in ([`SunRows`]) two more lights:
//! - `probe+sun`: the probe frame's sun and lamps found ([`crate::sun::SunDetector`]) and blended
//!   as disks of their own beside the rest of the frame on the dome (`[run] sun`), and
//! - `shadows+sun`: the suns found in the camera frame's shadows and solved beside the cells
//!   ([`crate::inverse::ShadowLight::estimate_with_suns`]), their disks traced the same way.
//!
//! The
//! cases beside the plain one: `half-hidden` (the shadowed pixels right of their median column
//! unusable, as if behind the real object), `saturated` (exposed 1.5× brighter: the sunlit floor clips and
//! is left out), and `no-shadow` (every shadowed pixel unusable: the solver must say the light is
//! unobservable and keep its last estimate).

use crate::blend::{BlendSums, tiled::blend_into};
use crate::bundle::Bundle;
use crate::calib::ProbeCalib;
use crate::config::Pipeline;
use crate::env::Environment;
use crate::eval::accuracy::{Accuracy, accuracy};
use crate::eval::synth::{Sensor, bracketed_hdr, expose_to_srgb8, render_probe};
use crate::eval::truth::{Quadrature, TruthImages};
use crate::eval::world::percentile_green;
use crate::inverse::{ShadowEstimate, ShadowLight};
use crate::probe::{ProbeFrame, ProbeSampler};
use glam::Vec3;
use serde::Serialize;
use std::time::Instant;

/// The `saturated` case's exposure over the plain one's: the sunlit floor clips, the shadows do not.
pub const SATURATED_GAIN: f32 = 1.5;

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShadowRow {
    /// Sky name.
    pub sky: String,
    /// `probe` or `shadows`.
    pub light: String,
    /// `plain`, `half-hidden`, `saturated` or `no-shadow`.
    pub case: String,
    /// Camera noise σ at full scale (the probe's own sensor has 0.004 in every row).
    pub noise: f64,
    /// Relative RMSE of the object's radiance.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the shadow ratio over the shadowed ground.
    pub rel_rmse_shadow: f64,
    /// Largest shadow-ratio error.
    pub max_shadow_error: f64,
    /// Whether the frame determined the light (always for the probe).
    pub observable: bool,
    /// Total luminance of the light over the truth's (1 is right; the scale the albedo sets).
    pub light_scale: f64,
    /// Solver figures (zero for the probe).
    pub lambda: f64,
    /// Effective parameters the shadows determine.
    pub effective_parameters: f64,
    /// Condition number of the solve's regularized system (0 for the probe's rows).
    pub condition: f64,
    /// Relative RMS residual of the solve.
    pub residual: f64,
    /// Pixels solved from.
    pub pixels: usize,
    /// Cholesky solves, and whether the NNLS converged.
    pub solves: usize,
    /// Whether the NNLS reached its KKT point.
    pub converged: bool,
    /// Time to sample the probe or solve the frame, ms.
    pub ms: f64,
    /// Suns (and lamps) blended as disks of their own (the `+sun` rows; 0 in the others).
    pub suns: usize,
    /// `shadows+sun`: the angle from each disk found in the shadows to the nearest true source of
    /// the sky, the largest, degrees (none without a known sky source or a disk).
    pub sun_error_deg: Option<f64>,
    /// `shadows+sun`: disks tried by the search in the shadows.
    pub sun_evaluations: usize,
    /// Bounces the bundle was baked with (`[bake] bounces`; the light from shadows solves with
    /// the same transport).
    pub bounces: u32,
    /// Bounces of the truth renderer the row is scored against (and the camera frame made from).
    pub truth_bounces: u32,
}

/// The truth renderer's interreflection for [`ScoredSky::new`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TruthPaths {
    /// Bounces after the direct light (0: direct only).
    pub bounces: u32,
    /// Paths per pixel.
    pub paths: u32,
}

/// A sky with its truth, ready to score.
pub struct ScoredSky {
    /// Name.
    pub name: String,
    /// Truth images.
    pub truth: TruthImages,
    /// The camera's full scale (1.1 × the 99th percentile of the scene's brightest channel).
    pub white: f32,
    /// The probe's weights, truth units.
    pub probe_weights: Vec<Vec3>,
    /// Time to sample the probe frame, ms.
    pub probe_ms: f64,
    /// The probe frame (bracketed HDR), for finding its suns, and its size.
    pub probe_hdr: Vec<f32>,
    /// The probe frame's size.
    pub probe_size: (u32, u32),
    /// The sky's own disks (a procedural sky's sun and lamps; none for an HDRI).
    pub true_suns: Vec<crate::env::Sun>,
    /// Bounces of the truth.
    pub truth_bounces: u32,
}

/// What the rows with suns of their own need: the scene the disks are traced in, the probe's
/// detector, its sampler (for the frame without its suns) and the search in the shadows.
pub struct SunRows<'a> {
    /// The camera.
    pub camera: &'a crate::scene::Camera,
    /// The scene model.
    pub scene: &'a crate::scene::Scene,
    /// Finds the probe frame's suns.
    pub detector: &'a crate::sun::SunDetector,
    /// Samples the frame without them.
    pub sampler: &'a ProbeSampler,
    /// `[run] sun`'s settings.
    pub settings: crate::sun::SunSettings,
}

impl ScoredSky {
    /// Render the truth of `env` for `p` (with `bounces`' interreflection, path vertices shaded on
    /// 1024 quadrature cells as `relight bench bounces` does) and sample its probe frame.
    ///
    /// # Errors
    /// A message if the quadrature or the probe frame cannot be made.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: &str,
        env: &dyn Environment,
        p: &Pipeline,
        probe: &ProbeCalib,
        sampler: &ProbeSampler,
        (truth_cells, bounces): (u32, TruthPaths),
        seed: u64,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Self, String> {
        let domain = p.dome.spec().domain;
        let q = Quadrature::new(env, domain, truth_cells).map_err(|e| e.to_string())?;
        let truth = if bounces.bounces == 0 {
            crate::eval::truth::render_with(&p.camera, &p.scene, &q, progress)
        } else {
            let vertex = Quadrature::new(env, domain, 1024).map_err(|e| e.to_string())?;
            let b = crate::eval::truth::TruthBounces {
                bounces: bounces.bounces,
                paths: bounces.paths,
                seed: 11 ^ seed,
                vertex: &vertex,
            };
            crate::eval::truth::render_with_bounces(&p.camera, &p.scene, &q, &b, progress)
        };
        // Exposed so that the scene's 99th percentile of its brightest channel is at 1/1.1: a warm
        // lamp's red is not clipped (the `saturated` case clips on purpose).
        let brightest: Vec<[f32; 3]> = truth
            .without_object
            .iter()
            .map(|v| [0.0, v[0].max(v[1]).max(v[2]), 0.0])
            .collect();
        let white = 1.1 * percentile_green(&brightest, 0.99).max(1e-6);
        let hdr = bracketed_hdr(&render_probe(env, probe, 2), white, 0.004, seed);
        let t0 = Instant::now();
        let probe_weights = sampler
            .sample(&ProbeFrame::Linear {
                width: probe.lens.width,
                height: probe.lens.height,
                data: &hdr,
            })
            .map_err(|e| e.to_string())?
            .radiance;
        let probe_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(Self {
            name: name.into(),
            truth,
            white,
            probe_weights,
            probe_ms,
            probe_hdr: hdr,
            probe_size: (probe.lens.width, probe.lens.height),
            true_suns: env.disks(),
            truth_bounces: bounces.bounces,
        })
    }
}

/// The camera frame of `sky` as a camera delivers it and relight linearizes it: truth without the
/// object, exposed at `white / gain` with noise `noise`, 8-bit sRGB, decoded.
pub fn camera_frame(sky: &ScoredSky, gain: f32, noise: f32, seed: u64) -> Vec<[f32; 3]> {
    let flat: Vec<f32> = sky.truth.without_object.iter().flatten().copied().collect();
    let bytes = expose_to_srgb8(
        &flat,
        &Sensor {
            white: sky.white / gain,
            noise,
            seed,
        },
    );
    crate::color::decode_srgb8(&bytes)
}

/// Score weights `r` (truth units) of `bundle` against `sky`.
pub fn score(bundle: &Bundle, sky: &ScoredSky, r: &[Vec3]) -> Accuracy {
    let all: Vec<u32> = (0..r.len() as u32).collect();
    let mut sums = BlendSums::default();
    blend_into(bundle, r, &all, &mut sums);
    accuracy(bundle, &sums, &sky.truth)
}

/// Score cell weights `r` and disks `suns` (radiance in truth units) of `bundle` against `sky`,
/// the disks traced as `[run] sun` traces them.
pub fn score_with_suns(
    bundle: &Bundle,
    sky: &ScoredSky,
    r: &[Vec3],
    suns: &[crate::env::Sun],
    ctx: &SunRows<'_>,
) -> Accuracy {
    let all: Vec<u32> = (0..r.len() as u32).collect();
    let mut sums = BlendSums::default();
    blend_into(bundle, r, &all, &mut sums);
    let frames: Vec<crate::sun::SunFrames> = suns
        .iter()
        .map(|d| crate::sun::SunFrames::render(ctx.camera, ctx.scene, bundle, d, ctx.settings.side))
        .collect();
    let sources: Vec<(&crate::sun::SunFrames, Vec3)> = frames
        .iter()
        .zip(suns)
        .map(|(f, d)| (f, d.radiance.as_vec3()))
        .collect();
    crate::sun::SunFrames::add_all(&sources, &mut sums);
    accuracy(bundle, &sums, &sky.truth)
}

fn total(r: &[Vec3]) -> f64 {
    crate::inverse::solve::total_luminance(r)
}

/// The light's total of cells `r` and disks `suns` (each as `L Ω` spread over a mean cell).
fn total_with_suns(bundle: &Bundle, r: &[Vec3], suns: &[crate::env::Sun]) -> f64 {
    let cell = bundle.dome().spec().domain.solid_angle() / bundle.dome().len() as f64;
    total(r)
        + suns
            .iter()
            .map(|s| {
                f64::from(crate::color::luminance(s.radiance.as_vec3())) * s.solid_angle() / cell
            })
            .sum::<f64>()
}

/// The rows of one sky: the probe, then the light from shadows at each camera noise, then the
/// extreme cases at the first noise.
///
/// The fallback of `no-shadow` is scored at the plain exposure (that of the light it keeps).
pub fn rows(
    bundle: &Bundle,
    sky: &ScoredSky,
    light: &mut ShadowLight,
    noises: &[f64],
    sun: Option<&SunRows<'_>>,
) -> Vec<ShadowRow> {
    let mut out = shadow_rows(bundle, sky, light, noises, None, &[]);
    if let Some(ctx) = sun {
        let (probe_row, probe_suns) = probe_sun_row(bundle, sky, ctx);
        out.insert(1, probe_row);
        // Directions against the sky's own disks, or (an HDRI) the probe's.
        let reference = if sky.true_suns.is_empty() {
            probe_suns
        } else {
            sky.true_suns.clone()
        };
        // On a copy: the search adds pixels to its observation, which the next sky's `shadows`
        // rows must not see.
        out.extend(
            shadow_rows(
                bundle,
                sky,
                &mut light.clone(),
                noises,
                Some(ctx),
                &reference,
            )
            .into_iter()
            .skip(1),
        );
    }
    let bounces = bundle_bounces(bundle);
    for r in &mut out {
        r.bounces = bounces;
    }
    out
}

/// The bounces `bundle` was baked with (its recorded `[bake] bounces`; 0 when absent).
pub fn bundle_bounces(bundle: &Bundle) -> u32 {
    bundle.meta().bake["bounces"]
        .as_u64()
        .map_or(0, |b| b as u32)
}

/// The largest angle, degrees, from a disk of `found` to the nearest of `reference` (none when
/// either is empty).
pub fn sun_error_deg(found: &[crate::env::Sun], reference: &[crate::env::Sun]) -> Option<f64> {
    if reference.is_empty() || found.is_empty() {
        return None;
    }
    Some(
        found
            .iter()
            .map(|f| {
                reference
                    .iter()
                    .map(|r| f.direction.angle_between(r.direction).to_degrees())
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max),
    )
}

/// The `probe+sun` row: the probe frame's suns out of the dome, blended as disks.
fn probe_sun_row(
    bundle: &Bundle,
    sky: &ScoredSky,
    ctx: &SunRows<'_>,
) -> (ShadowRow, Vec<crate::env::Sun>) {
    let t0 = Instant::now();
    let mut rest = Vec::new();
    let found = ctx
        .detector
        .detect_all(&sky.probe_hdr, ctx.settings.max_sources, &mut rest);
    let frame = if found.is_empty() {
        sky.probe_hdr.clone()
    } else {
        rest
    };
    let (w, h) = sky.probe_size;
    let r = ctx
        .sampler
        .sample(&ProbeFrame::Linear {
            width: w,
            height: h,
            data: &frame,
        })
        .map(|w| w.radiance)
        .unwrap_or_else(|_| sky.probe_weights.clone());
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let suns: Vec<crate::env::Sun> = found.iter().map(|g| g.sun).collect();
    let a = score_with_suns(bundle, sky, &r, &suns, ctx);
    let truth_total = total(&sky.probe_weights).max(1e-30);
    let mut row = row(
        sky,
        "probe+sun",
        "plain",
        0.004,
        &a,
        None,
        total_with_suns(bundle, &r, &suns) / truth_total,
        ms,
    );
    row.suns = suns.len();
    row.sun_error_deg = sun_error_deg(&suns, &sky.true_suns);
    (row, suns)
}

/// The probe row and the light from shadows' rows of every case, with suns searched for in the
/// shadows when `sun` is given.
fn shadow_rows(
    bundle: &Bundle,
    sky: &ScoredSky,
    light: &mut ShadowLight,
    noises: &[f64],
    sun: Option<&SunRows<'_>>,
    reference: &[crate::env::Sun],
) -> Vec<ShadowRow> {
    light.reset();
    let pristine = light.clone();
    let truth_total = total(&sky.probe_weights).max(1e-30);
    let mut out = Vec::new();
    let a = score(bundle, sky, &sky.probe_weights);
    out.push(row(
        sky,
        "probe",
        "plain",
        0.004,
        &a,
        None,
        1.0,
        sky.probe_ms,
    ));
    let obs = light.observation().clone();
    type Hide<'h> = &'h dyn Fn(&crate::inverse::Observation, usize) -> bool;
    let mut run = |case: &str, gain: f32, noise: f64, hide: Hide<'_>, seed: u64| {
        // With suns, each case from the observation of the grid alone (the search adds pixels
        // along the edges it finds); `no-shadow` keeps the last light, disks included.
        if sun.is_some() && case != "no-shadow" {
            *light = pristine.clone();
        }
        let mut frame = camera_frame(sky, gain, noise as f32, seed);
        let now = light.observation();
        for (j, &p) in now.pixels.iter().enumerate() {
            if hide(now, j) {
                frame[p as usize] = [f32::NAN; 3];
            }
        }
        let t0 = Instant::now();
        let est = match sun {
            Some(ctx) => light.estimate_with_suns(
                &frame,
                ctx.camera,
                ctx.scene,
                &crate::inverse::SunSearch::new(ctx.settings.max_sources, ctx.settings.side),
            ),
            None => light.estimate(&frame),
        };
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        // Camera units → truth units: at this exposure, or, for the last good estimate the solver
        // fell back to, at the plain cases' exposure it was solved at.
        let scale = if est.observable {
            sky.white / gain
        } else {
            sky.white
        };
        let r: Vec<Vec3> = est.radiance.iter().map(|v| *v * scale).collect();
        let suns: Vec<crate::env::Sun> = est
            .suns
            .iter()
            .map(|d| crate::env::Sun {
                radiance: d.radiance * f64::from(scale),
                ..*d
            })
            .collect();
        let a = match sun {
            Some(ctx) => score_with_suns(bundle, sky, &r, &suns, ctx),
            None => score(bundle, sky, &r),
        };
        let mut row = row(
            sky,
            if sun.is_some() {
                "shadows+sun"
            } else {
                "shadows"
            },
            case,
            noise,
            &a,
            Some(&est),
            total_with_suns(bundle, &r, &suns) / truth_total,
            ms,
        );
        row.suns = suns.len();
        row.sun_error_deg = sun_error_deg(&suns, reference);
        out.push(row);
    };
    for (k, &noise) in noises.iter().enumerate() {
        run("plain", 1.0, noise, &|_, _| false, k as u64);
    }
    let noise = noises.first().copied().unwrap_or(0.0);
    // Half the shadow hidden: shadowed pixels right of their median column.
    let mut xs: Vec<u32> = (0..obs.pixels.len())
        .filter(|&j| obs.shadowed[j])
        .map(|j| obs.pixels[j] % obs.width)
        .collect();
    xs.sort_unstable();
    let median = xs.get(xs.len() / 2).copied().unwrap_or(0);
    run(
        "half-hidden",
        1.0,
        noise,
        &|o, j| o.shadowed[j] && o.pixels[j] % o.width > median,
        7,
    );
    // No shadow before the saturated case: its fallback is then the half-hidden light, solved at
    // the plain exposure the row is scored at.
    run("no-shadow", 1.0, noise, &|o, j| o.shadowed[j], 9);
    run("saturated", SATURATED_GAIN, noise, &|_, _| false, 8);
    out
}

#[allow(clippy::too_many_arguments)]
fn row(
    sky: &ScoredSky,
    light: &str,
    case: &str,
    noise: f64,
    a: &Accuracy,
    est: Option<&ShadowEstimate>,
    light_scale: f64,
    ms: f64,
) -> ShadowRow {
    ShadowRow {
        sky: sky.name.clone(),
        light: light.into(),
        case: case.into(),
        noise,
        rel_rmse_object: a.rel_rmse_object,
        rel_rmse_shadow: a.rel_rmse_shadow,
        max_shadow_error: a.max_shadow_error,
        observable: est.is_none_or(|e| e.observable),
        light_scale,
        lambda: est.map_or(0.0, |e| e.lambda),
        effective_parameters: est.map_or(0.0, |e| e.effective_parameters),
        condition: est.map_or(0.0, |e| e.condition),
        residual: est.map_or(0.0, |e| e.residual),
        pixels: est.map_or(0, |e| e.pixels),
        solves: est.map_or(0, |e| e.solves),
        converged: est.is_none_or(|e| e.converged),
        ms,
        suns: 0,
        sun_error_deg: None,
        sun_evaluations: est.map_or(0, |e| e.sun_evaluations),
        bounces: 0,
        truth_bounces: sky.truth_bounces,
    }
}
