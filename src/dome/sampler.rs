//! Directions inside one cell, for the bake's strata: [`CellBounds::direction`] without a `sin_cos`
//! per sample.
//!
//! A sample at `(u, v)` of the cell's `(z, φ)` rectangle is `ω = (s cos φ, s sin φ, z)` with
//! `z = z_top − u·Δz`, `s = √(1 − z²)`, `φ = φ₀ + v·Δφ`. Writing `φ = φ_m + δ` about the cell's
//! middle azimuth `φ_m = φ₀ + Δφ/2`, `δ = (v − ½)·Δφ`, the angle sum gives
//!
//! ```text
//! cos φ = cos φ_m cos δ − sin φ_m sin δ,    sin φ = sin φ_m cos δ + cos φ_m sin δ
//! ```
//!
//! with `cos φ_m`, `sin φ_m` once per cell and `sin δ`, `cos δ` from fdlibm's kernel polynomials
//! (`__kernel_sin`, `__kernel_cos`: minimax on `|δ| ≤ π/4`, under one ulp there). The result is
//! within a few ulps of `sin_cos` (`tests/dome.rs` holds it to 4·10⁻¹⁶); a cell wider than `π/2`
//! in azimuth (a polar cap, a ring of fewer than four cells) takes `sin_cos` itself. The bake's
//! directions therefore differ from `direction`'s in the last bits: a ray that grazes an edge to
//! within 10⁻¹⁶ may be decided the other way, nothing else.

use super::CellBounds;
use glam::DVec3;
use std::f64::consts::FRAC_PI_2;

/// One cell's sample directions ([`CellBounds::sampler`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellSampler {
    bounds: CellBounds,
    /// `(cos φ_m, sin φ_m)`, or `None` for a cell too wide for the polynomials.
    middle: Option<(f64, f64)>,
}

impl CellBounds {
    /// The cell's [`CellSampler`].
    pub fn sampler(&self) -> CellSampler {
        let middle = (self.phi_width <= FRAC_PI_2).then(|| {
            let (s, c) = (self.phi_start + 0.5 * self.phi_width).sin_cos();
            (c, s)
        });
        CellSampler {
            bounds: *self,
            middle,
        }
    }
}

impl CellSampler {
    /// The direction at `(u, v) ∈ [0, 1]²` of the cell: [`CellBounds::direction`] to within a
    /// few ulps.
    #[inline]
    pub fn direction(&self, u: f64, v: f64) -> DVec3 {
        let b = &self.bounds;
        let z = b.z_top - u * (b.z_top - b.z_bottom);
        let s = (1.0 - z * z).max(0.0).sqrt();
        let (cos_phi, sin_phi) = match self.middle {
            Some((cm, sm)) => {
                let (sd, cd) = sin_cos_small((v - 0.5) * b.phi_width);
                (cm * cd - sm * sd, sm * cd + cm * sd)
            }
            None => {
                let (s, c) = (b.phi_start + v * b.phi_width).sin_cos();
                (c, s)
            }
        };
        DVec3::new(s * cos_phi, s * sin_phi, z)
    }
}

/// `(sin x, cos x)` for `|x| ≤ π/4`: fdlibm's `__kernel_sin` and `__kernel_cos` (tail `y = 0`),
/// whose minimax coefficients hold the error under one ulp on that range.
#[inline]
// The coefficients as fdlibm publishes them, digit for digit (they round to the same doubles).
#[allow(clippy::excessive_precision)]
pub fn sin_cos_small(x: f64) -> (f64, f64) {
    const S1: f64 = -1.666_666_666_666_663_243_48e-1;
    const S2: f64 = 8.333_333_333_322_489_461_24e-3;
    const S3: f64 = -1.984_126_982_985_794_931_34e-4;
    const S4: f64 = 2.755_731_370_707_006_767_89e-6;
    const S5: f64 = -2.505_076_025_340_686_341_95e-8;
    const S6: f64 = 1.589_690_995_211_550_102_21e-10;
    const C1: f64 = 4.166_666_666_666_660_190_37e-2;
    const C2: f64 = -1.388_888_888_887_410_957_49e-3;
    const C3: f64 = 2.480_158_728_947_672_941_78e-5;
    const C4: f64 = -2.755_731_435_139_066_330_35e-7;
    const C5: f64 = 2.087_572_321_298_174_827_90e-9;
    const C6: f64 = -1.135_964_755_778_819_482_65e-11;
    let z = x * x;
    let sin = x + x * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let r = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    // fdlibm's cos: 1 − (z/2 − z·r), with the split `w = 1 − z/2` for |x| > 0.3 to keep the
    // subtraction exact.
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cos = w + (((1.0 - w) - hz) + z * r);
    (sin, cos)
}
