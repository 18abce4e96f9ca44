//! What interreflection buys (`relight bench bounces`): bundles baked with 0, 1, 2 … bounces,
//! each blended with the sky's own cell radiances (no probe, so the light model's only error is
//! what the bundle leaves out) and scored against the truth renderer with more bounces
//! ([`crate::eval::truth::render_with_bounces`]) by [`crate::eval::accuracy`].

use crate::blend::{BlendSums, tiled::blend_into};
use crate::bundle::Bundle;
use crate::dome::Dome;
use crate::env::{Environment, supersampled_means};
use crate::eval::accuracy::{Accuracy, accuracy};
use crate::eval::truth::TruthImages;
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::time::Instant;

/// One bundle under one sky.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BounceRow {
    /// The sky.
    pub sky: String,
    /// Bounces the bundle was baked with.
    pub bounces: u32,
    /// Bounces of the truth it is scored against.
    pub truth_bounces: u32,
    /// Relative RMSE of object radiance.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the shadow ratio where either ratio is off 1 by over 1 %.
    pub rel_rmse_shadow: f64,
    /// Largest ratio error.
    pub max_shadow_error: f64,
    /// Pixels the ratio was scored on.
    pub shadow_pixels: usize,
    /// Largest ratio the blend gives on the floor (> 1: light the object reflects onto it).
    pub max_ratio: f64,
    /// Bake time, seconds (as the bundle records it).
    pub bake_seconds: f64,
    /// Bundle size, bytes.
    pub bundle_bytes: u64,
    /// Median time of a blend of every cell, ms.
    pub blend_ms: f64,
}

/// The sky's mean radiance over each cell of `dome`: the sky without its disks by 8 × 8
/// supersampling, plus each disk's power (`L·ΔΩ_disk`) spread over the cell holding its centre.
/// In the truth's units, so that `Σ r_i T_i` is the radiance the truth renders, up to the light
/// model's error.
pub fn cell_radiance(env: &dyn Environment, dome: &Dome) -> Vec<Vec3> {
    struct WithoutDisks<'a>(&'a dyn Environment);
    impl Environment for WithoutDisks<'_> {
        fn radiance(&self, d: DVec3) -> DVec3 {
            self.0.radiance_without_disks(d)
        }
    }
    let mut means = supersampled_means(&WithoutDisks(env), dome.partition(), 8);
    let omega = dome.partition().cell_solid_angle();
    for disk in env.disks() {
        if let Some(i) = dome.partition().cell_of(disk.direction) {
            means[i as usize] += disk.radiance * (disk.solid_angle() / omega);
        }
    }
    means.into_iter().map(|m| m.as_vec3()).collect()
}

/// Blend every cell of `bundle` with `r` (timed: median of `repeats`) and score it.
pub fn score(
    bundle: &Bundle,
    r: &[Vec3],
    truth: &TruthImages,
    repeats: usize,
) -> (Accuracy, f64, f64, BlendSums) {
    let kept: Vec<u32> = (0..bundle.sources() as u32).collect();
    let mut sums = BlendSums::default();
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        blend_into(bundle, r, &kept, &mut sums);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let max_ratio = sums
        .shadow
        .iter()
        .zip(&sums.unshadowed)
        .map(|(d, s)| {
            f64::from(crate::composite::shadow_ratio(
                crate::color::luminance(Vec3::from(*d)),
                crate::color::luminance(Vec3::from(*s)),
            ))
        })
        .fold(0.0, f64::max);
    (
        accuracy(bundle, &sums, truth),
        times[times.len() / 2],
        max_ratio,
        sums,
    )
}
