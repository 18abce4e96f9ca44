//! The sampling plan: where to put a point light, and with what weight, so that the harmonic
//! images of band `B` follow from the images by a finite sum.
//!
//! **Theorem and grid.** The equiangular sampling theorem of Driscoll and Healy (1994): a
//! function on the sphere of band limit `2B` (here the product of an image's light dependence and
//! a harmonic, both of band `B`) is integrated exactly by the `2B × 2B` grid
//!
//! ```text
//! θ_j = π (2j + 1) / (4B),  j < 2B          (equiangular polar angle, from the zenith)
//! φ_k = 2π k / (2B),        k < 2B          (equiangular azimuth: a turntable's steps)
//! ∫ f dω ≈ Σ_jk w_j (2π / 2B) f(θ_j, φ_k)
//! ```
//!
//! with `w_j` the weights of Fejér's first rule in `x = cos θ` on those nodes,
//! `w_j = (2/N)(1 − 2 Σ_{k=1}^{⌊N/2⌋} cos(2kθ_j)/(4k² − 1))`, `N = 2B`, exact for polynomials
//! of degree below `N` — which is what the θ-part of a product of two harmonics with `l < B` is
//! once its azimuth has been integrated exactly by the `2B` steps. A rig with a light array on an
//! arc (the `2B` elevations) rotated on a turntable (the `2B` azimuths) takes `4B²` images.

use super::sh::{harmonic_count, real_sh};
use glam::DVec3;
use serde::Serialize;
use std::f64::consts::{PI, TAU};

/// Fejér's first-rule weights on `n` nodes `x_j = cos θ_j`, `θ_j = π(2j + 1)/(2n)`, for
/// `∫_{−1}^{1} g(x) dx` (they sum to 2).
pub fn fejer_weights(n: usize) -> Vec<f64> {
    (0..n)
        .map(|j| {
            let theta = PI * (2 * j + 1) as f64 / (2 * n) as f64;
            let tail: f64 = (1..=n / 2)
                .map(|k| {
                    let k = k as f64;
                    (2.0 * k * theta).cos() / (4.0 * k * k - 1.0)
                })
                .sum();
            2.0 / n as f64 * (1.0 - 2.0 * tail)
        })
        .collect()
}

/// One light position of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LightSample {
    /// Elevation above the object's horizontal plane, degrees (`90° − θ`).
    pub elevation_deg: f64,
    /// Azimuth (turntable angle), degrees.
    pub azimuth_deg: f64,
    /// Unit direction towards the light (z up).
    pub direction: [f64; 3],
    /// Quadrature weight, steradians (the weights sum to 4π).
    pub weight: f64,
}

/// The Driscoll–Healy plan for band `B`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SamplingPlan {
    /// Band: harmonics with `l < band`.
    pub band: u32,
    /// Elevations (the arc's lights).
    pub elevations: usize,
    /// Azimuths (turntable steps).
    pub azimuths: usize,
    /// Every light position, elevation-major.
    pub samples: Vec<LightSample>,
}

impl SamplingPlan {
    /// The plan for band `band` (≥ 1): `2B` elevations × `2B` azimuths.
    ///
    /// # Panics
    /// If `band` is 0.
    pub fn driscoll_healy(band: u32) -> Self {
        assert!(band > 0, "a plan needs band ≥ 1");
        let n = 2 * band as usize;
        let w = fejer_weights(n);
        let dphi = TAU / n as f64;
        let mut samples = Vec::with_capacity(n * n);
        for (j, wj) in w.iter().enumerate() {
            let theta = PI * (2 * j + 1) as f64 / (2 * n) as f64;
            for k in 0..n {
                let phi = dphi * k as f64;
                let d = DVec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                );
                samples.push(LightSample {
                    elevation_deg: 90.0 - theta.to_degrees(),
                    azimuth_deg: phi.to_degrees(),
                    direction: d.to_array(),
                    weight: wj * dphi,
                });
            }
        }
        Self {
            band,
            elevations: n,
            azimuths: n,
            samples,
        }
    }

    /// Images the plan takes.
    pub fn images(&self) -> usize {
        self.samples.len()
    }

    /// `∫ f dω` by the plan's quadrature.
    pub fn integrate(&self, f: impl Fn(DVec3) -> f64) -> f64 {
        self.samples
            .iter()
            .map(|s| s.weight * f(DVec3::from_array(s.direction)))
            .sum()
    }

    /// SH coefficients `∫ f Y_lm dω` (`l < band`) of a function of the light direction known at
    /// the plan's samples (`values[i]` at `samples[i]`): exact when `f` has band `band`.
    ///
    /// # Panics
    /// If `values` does not have one value per sample.
    pub fn project(&self, values: &[f64]) -> Vec<f64> {
        assert_eq!(values.len(), self.samples.len(), "one value per sample");
        let mut out = vec![0.0; harmonic_count(self.band)];
        let mut y = Vec::new();
        for (s, v) in self.samples.iter().zip(values) {
            real_sh(self.band, DVec3::from_array(s.direction), &mut y);
            for (o, yk) in out.iter_mut().zip(&y) {
                *o += s.weight * v * yk;
            }
        }
        out
    }
}
