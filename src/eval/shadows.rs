//! The light from shadows against the probe, on known skies (`relight bench shadows`).
//!
//! For each sky the truth renderer draws the scene with and without the virtual object; the camera
//! frame is the truth without it, exposed to 8-bit sRGB with the sensor noise of the row and
//! linearized again, as a camera's frames are. The light is then
//! - `probe`: the probe frame (bracketed HDR, [`crate::eval::synth`]) sampled on the dome, or
//! - `shadows`: solved from the camera frame ([`crate::inverse`]),
//!
//! blended over every cell and scored by [`accuracy`] (object radiance and shadow ratio). The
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
}

impl ScoredSky {
    /// Render the truth of `env` for `p` and sample its probe frame.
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
        truth_cells: u32,
        seed: u64,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Self, String> {
        let q =
            Quadrature::new(env, p.dome.spec().domain, truth_cells).map_err(|e| e.to_string())?;
        let truth = crate::eval::truth::render_with(&p.camera, &p.scene, &q, progress);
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

fn total(r: &[Vec3]) -> f64 {
    crate::inverse::solve::total_luminance(r)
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
) -> Vec<ShadowRow> {
    light.reset();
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
    let mut run = |case: &str, gain: f32, noise: f64, hide: &dyn Fn(usize) -> bool, seed: u64| {
        let mut frame = camera_frame(sky, gain, noise as f32, seed);
        for (j, &p) in obs.pixels.iter().enumerate() {
            if hide(j) {
                frame[p as usize] = [f32::NAN; 3];
            }
        }
        let t0 = Instant::now();
        let est = light.estimate(&frame);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        // Camera units → truth units: at this exposure, or, for the last good estimate the solver
        // fell back to, at the plain cases' exposure it was solved at.
        let scale = if est.observable {
            sky.white / gain
        } else {
            sky.white
        };
        let r: Vec<Vec3> = est.radiance.iter().map(|v| *v * scale).collect();
        let a = score(bundle, sky, &r);
        out.push(row(
            sky,
            "shadows",
            case,
            noise,
            &a,
            Some(&est),
            total(&r) / truth_total,
            ms,
        ));
    };
    for (k, &noise) in noises.iter().enumerate() {
        run("plain", 1.0, noise, &|_| false, k as u64);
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
        &|j| obs.shadowed[j] && obs.pixels[j] % obs.width > median,
        7,
    );
    // No shadow before the saturated case: its fallback is then the half-hidden light, solved at
    // the plain exposure the row is scored at.
    run("no-shadow", 1.0, noise, &|j| obs.shadowed[j], 9);
    run("saturated", SATURATED_GAIN, noise, &|_| false, 8);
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
    }
}
