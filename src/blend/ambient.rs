//! Ambient fill: cells dropped by pruning still contribute, through one precomputed frame, at the
//! mean radiance of the dropped cells instead of nothing.
//!
//! With `U = Σ_all T_i` (the blend under unit radiance everywhere, computed once per bundle) and
//! `r̄ = Σ_{i∈D} r_i E_i / Σ_{i∈D} E_i` (the dropped cells' energy-weighted mean radiance),
//!
//! ```text
//! I ≈ Σ_{i∈K} r_i T_i + r̄ Σ_{i∈D} T_i  =  Σ_{i∈K} (r_i − r̄) T_i + r̄ U
//! ```
//!
//! — the same cells read as plain pruning, plus one pass over `U`. It is exact when the dropped cells
//! share one radiance, and keeps the dropped light's total energy (per channel) in any case.

use super::BlendSums;
use super::tiled::blend_into;
use crate::bundle::Bundle;
use glam::Vec3;

/// The precomputed unit frame of a bundle.
#[derive(Debug, Clone)]
pub struct AmbientFill {
    unit: BlendSums,
}

impl AmbientFill {
    /// Blend every cell at unit radiance, once.
    pub fn new(bundle: &Bundle) -> Self {
        let n = bundle.sources();
        let mut unit = BlendSums::default();
        blend_into(
            bundle,
            &vec![Vec3::ONE; n],
            &(0..n as u32).collect::<Vec<_>>(),
            &mut unit,
        );
        Self { unit }
    }

    /// Blend the `kept` cells of `r` into `out`, filling in the others at their mean radiance
    /// (weighted by `energy`, see [`crate::prune::cell_energy`]). Returns the plane bytes read and `r̄`.
    ///
    /// # Panics
    /// If `r` or `energy` do not have one entry per cell.
    pub fn blend(
        &self,
        bundle: &Bundle,
        r: &[Vec3],
        energy: &[f64],
        kept: &[u32],
        out: &mut BlendSums,
    ) -> (u64, Vec3) {
        assert_eq!(r.len(), energy.len());
        let mut is_kept = vec![false; r.len()];
        for &i in kept {
            is_kept[i as usize] = true;
        }
        let (mut sum, mut weight) = (glam::DVec3::ZERO, 0.0f64);
        for (i, (ri, e)) in r.iter().zip(energy).enumerate() {
            if !is_kept[i] {
                sum += ri.as_dvec3() * *e;
                weight += *e;
            }
        }
        let mean = if weight > 0.0 {
            (sum / weight).as_vec3()
        } else {
            Vec3::ZERO
        };
        let shifted: Vec<Vec3> = r.iter().map(|v| *v - mean).collect();
        let bytes = blend_into(bundle, &shifted, kept, out);
        for (o, u) in [
            (&mut out.object, &self.unit.object),
            (&mut out.unshadowed, &self.unit.unshadowed),
            (&mut out.shadow, &self.unit.shadow),
        ] {
            for (a, b) in o.iter_mut().zip(u) {
                for c in 0..3 {
                    a[c] += mean[c] * b[c];
                }
            }
        }
        (bytes, mean)
    }

    /// The error bound a fill declares: the dropped cells' spread about their mean,
    /// `Σ_{i∈D} lum|r_i − r̄| E_i / Σ_i lum(r_i) E_i` (relative L1 of the blend; 0 when every dropped
    /// cell has the mean radiance, where the fill is exact). `mean` is what [`Self::blend`] returned.
    pub fn bound(r: &[Vec3], energy: &[f64], kept: &[u32], mean: Vec3) -> f64 {
        use crate::color::luminance;
        let mut is_kept = vec![false; r.len()];
        for &k in kept {
            is_kept[k as usize] = true;
        }
        let (mut left, mut total) = (0.0f64, 0.0f64);
        for (i, (ri, e)) in r.iter().zip(energy).enumerate() {
            total += f64::from(luminance(*ri).max(0.0)) * e;
            if !is_kept[i] {
                left += f64::from(luminance((*ri - mean).abs())) * e;
            }
        }
        if total > 0.0 { left / total } else { 0.0 }
    }

    /// Bytes a fill reads beyond the kept cells' planes: the unit frame, f32 RGB over the region.
    pub fn unit_bytes(bundle: &Bundle) -> u64 {
        12 * (bundle.region().object.len() + 2 * bundle.region().influence.len()) as u64
    }
}
