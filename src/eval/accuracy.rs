//! How far a blend is from the truth renderer, in the two numbers the speed/accuracy trade reports,
//! computed in linear light from the blend's sums (no camera, no 8-bit rounding in between):
//!
//! - **object**: relative RMSE of the object's radiance, `‖ρ Σ r_i T°_i − L_truth‖ / ‖L_truth‖` over
//!   the object pixels, all three channels;
//! - **shadow**: relative RMSE of the shadow ratio over the ground the object changes,
//!   `‖ρ̂ − ρ‖ / ‖ρ‖` over the influence pixels where either ratio is off 1 by more than
//!   `SHADOW_LEVEL` (under `1 − SHADOW_LEVEL` in its shadow; above `1 + SHADOW_LEVEL` where light
//!   it reflects brightens the floor, with interreflection), with
//!   `ρ̂ = 1 − lum(Σ r_i D_i)/lum(Σ r_i Tˢ_i)` (as the compositor applies it, [`shadow_ratio`]) and
//!   `ρ = lum(L_with)/lum(L_without)` from the truth images. Pixels where both ratios are 1 (lit floor)
//!   would only dilute it. The largest `|ρ̂ − ρ|` is reported too: a visible edge is a large one.
//!
//! Also [`relative_l1`], the error measure that pruning and the cut declare a bound for.

use crate::blend::BlendSums;
use crate::bundle::Bundle;
use crate::composite::{MAX_GAIN, shadow_ratio};
use crate::eval::truth::TruthImages;
use crate::prune::luminance;
use glam::Vec3;
use serde::Serialize;

/// A ground pixel is scored where its ratio is off 1 by more than `SHADOW_LEVEL`.
pub const SHADOW_LEVEL: f32 = 0.01;

/// The blend's error against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Accuracy {
    /// Relative RMSE of object radiance.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the shadow ratio over the shadowed ground.
    pub rel_rmse_shadow: f64,
    /// Largest shadow-ratio error.
    pub max_shadow_error: f64,
    /// Shadowed ground pixels scored.
    pub shadow_pixels: usize,
}

/// Score `sums` (a blend of `bundle` with radiance weights in the truth's units) against `truth`.
///
/// # Panics
/// If `sums` is not a blend of `bundle` or `truth` is not the bundle's size.
pub fn accuracy(bundle: &Bundle, sums: &BlendSums, truth: &TruthImages) -> Accuracy {
    let region = bundle.region();
    assert_eq!(
        sums.object.len(),
        region.object.len(),
        "a blend of this bundle"
    );
    assert_eq!(
        truth.with_object.len(),
        bundle.class_map().len(),
        "truth of the bundle's size"
    );
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (k, &p) in region.object.pixels.iter().enumerate() {
        let a = bundle.albedo(false, k);
        for ((a, s), t) in a
            .iter()
            .zip(&sums.object[k])
            .zip(&truth.with_object[p as usize])
        {
            let (est, t) = (f64::from(a * s), f64::from(*t));
            num += (est - t).powi(2);
            den += t * t;
        }
    }
    let rel_rmse_object = if den > 0.0 { (num / den).sqrt() } else { 0.0 };
    let (mut num, mut den, mut max, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for (k, &p) in region.influence.pixels.iter().enumerate() {
        let est = shadow_ratio(
            luminance(Vec3::from(sums.shadow[k])),
            luminance(Vec3::from(sums.unshadowed[k])),
        );
        let with = luminance(Vec3::from(truth.with_object[p as usize]));
        let without = luminance(Vec3::from(truth.without_object[p as usize]));
        let t = if without > 0.0 {
            (with / without).clamp(0.0, MAX_GAIN)
        } else {
            1.0
        };
        if (est - 1.0).abs() <= SHADOW_LEVEL && (t - 1.0).abs() <= SHADOW_LEVEL {
            continue;
        }
        let e = f64::from(est - t);
        num += e * e;
        den += f64::from(t) * f64::from(t);
        max = max.max(e.abs());
        n += 1;
    }
    Accuracy {
        rel_rmse_object,
        rel_rmse_shadow: if den > 0.0 { (num / den).sqrt() } else { 0.0 },
        max_shadow_error: max,
        shadow_pixels: n,
    }
}

/// Relative L1 error of the luminance of `approx` against `exact` over the region — object pixels'
/// `Σ r T°` and influence pixels' `Σ r Tˢ`, the two sums a source's energy `E_i` weighs
/// ([`crate::prune::cell_energy`]) — the quantity whose bound pruning
/// ([`crate::prune::PruneReport::dropped_energy_fraction`]) and the cut
/// ([`crate::cut::Cut::estimated_error`]) declare.
pub fn relative_l1(exact: &BlendSums, approx: &BlendSums) -> f64 {
    let lum = |v: &[f32; 3]| f64::from(luminance(Vec3::from(*v)));
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (e, a) in exact
        .object
        .iter()
        .zip(&approx.object)
        .chain(exact.unshadowed.iter().zip(&approx.unshadowed))
    {
        let (e, a) = (lum(e), lum(a));
        num += (e - a).abs();
        den += e.abs();
    }
    if den > 0.0 { num / den } else { 0.0 }
}
