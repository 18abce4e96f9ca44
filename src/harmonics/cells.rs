//! Harmonic images of a baked bundle, projected from its cell frames by quadrature, and the SH
//! coefficients of a probe's cell radiances: the band-limited light model.
//!
//! With `ȳ_lm,i = (1/ΔΩ_i) ∫_cell_i Y_lm dω` (each cell's mean of each harmonic, midpoint rule
//! on a `k × k` grid of the cell's equal-area parametrization), a light with cell radiances
//! `r_i` has SH coefficients `L_lm = Σ_i r_i ΔΩ_i ȳ_lm,i`, its band-`B` part
//! `L_B(ω) = Σ_{l<B} L_lm Y_lm(ω)` has cell means `r'_i = Σ_lm L_lm ȳ_lm,i`, and the image
//! under it is
//!
//! ```text
//! I_B = Σ_i r'_i T_i = Σ_lm L_lm H_lm,     H_lm = Σ_i ȳ_lm,i T_i
//! ```
//!
//! — `B²` harmonic images, each a fixed combination of the cell frames. [`band_limited_weights`]
//! gives the `r'_i`, so that a blend of the bundle with them is the harmonic-image relighting
//! exactly (linearity), at any band.

use super::sh::{harmonic_count, real_sh};
use crate::dome::Dome;
use glam::{DVec3, Vec3};

/// Each cell's mean of each harmonic with `l < band`: `ȳ[i · B² + h]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CellHarmonics {
    /// Band.
    pub band: u32,
    /// `ȳ_lm,i`, cell-major.
    pub means: Vec<f64>,
    /// `ΔΩ_i`.
    pub solid_angles: Vec<f64>,
}

impl CellHarmonics {
    /// `ȳ` of every cell of `dome` on a `k × k` midpoint grid per cell.
    pub fn new(dome: &Dome, band: u32, k: u32) -> Self {
        let h = harmonic_count(band);
        let k = k.max(1);
        let mut means = vec![0.0; dome.len() * h];
        let mut y = Vec::new();
        for (i, cell) in dome.cells().iter().enumerate() {
            let m = &mut means[i * h..(i + 1) * h];
            for a in 0..k {
                for b in 0..k {
                    let d = cell.bounds.direction(
                        (f64::from(a) + 0.5) / f64::from(k),
                        (f64::from(b) + 0.5) / f64::from(k),
                    );
                    real_sh(band, d, &mut y);
                    for (acc, v) in m.iter_mut().zip(&y) {
                        *acc += v;
                    }
                }
            }
            m.iter_mut().for_each(|v| *v /= f64::from(k * k));
        }
        Self {
            band,
            means,
            solid_angles: dome.cells().iter().map(|c| c.solid_angle).collect(),
        }
    }

    /// `L_lm = Σ_i r_i ΔΩ_i ȳ_lm,i`, RGB, for cell radiances `r`.
    ///
    /// # Panics
    /// If `r` does not have one radiance per cell.
    pub fn light_coefficients(&self, r: &[Vec3]) -> Vec<DVec3> {
        let h = harmonic_count(self.band);
        assert_eq!(r.len() * h, self.means.len(), "one radiance per cell");
        let mut out = vec![DVec3::ZERO; h];
        for (i, ri) in r.iter().enumerate() {
            let w = ri.as_dvec3() * self.solid_angles[i];
            for (o, y) in out.iter_mut().zip(&self.means[i * h..(i + 1) * h]) {
                *o += w * *y;
            }
        }
        out
    }
}

/// The cell weights of the band-limited light: `r'_i = Σ_lm L_lm ȳ_lm,i`, the cell means of
/// `L_B`. A blend with them is `Σ_lm L_lm H_lm`.
pub fn band_limited_weights(ch: &CellHarmonics, r: &[Vec3]) -> Vec<Vec3> {
    let l = ch.light_coefficients(r);
    let h = l.len();
    (0..r.len())
        .map(|i| {
            ch.means[i * h..(i + 1) * h]
                .iter()
                .zip(&l)
                .map(|(y, c)| *c * *y)
                .sum::<DVec3>()
                .as_vec3()
        })
        .collect()
}
