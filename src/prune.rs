//! Pruning: which cells a blend uses.
//!
//! - [`Pruning::Threshold`] is the paper's rule: skip cells whose radiance (luminance of `r_i`) is
//!   under a threshold, absolute or relative to the brightest cell.
//! - [`Pruning::ErrorBudget`] ranks cells by *contribution* `c_i = lum(r_i)·E_i`, with `E_i` the energy
//!   of the cell's frames over the region (`Σ_p T°_i + Σ_p Tˢ_i`), and keeps the fewest cells whose
//!   dropped contributions sum to at most the budget's fraction of the total.
//! - [`Pruning::Count`] keeps the `k` largest contributions (for speed/accuracy tables).
//!
//! Every pruning reports what it dropped: the count and the estimated energy fraction
//! `Σ_dropped c_i / Σ_all c_i` — the relative L1 error of `Σ r_i O_i` over the region that the dropped
//! cells cause, since every frame is non-negative.

use crate::bundle::{Bundle, Plane, PlaneSet};
pub use crate::color::luminance;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A pruning rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Pruning {
    /// Keep every cell.
    None,
    /// The paper's rule: keep cells with `lum(r_i) ≥ max(absolute, relative · max_j lum(r_j))`.
    Threshold {
        /// Absolute luminance threshold.
        #[serde(default)]
        absolute: f32,
        /// Threshold relative to the brightest cell.
        #[serde(default)]
        relative: f32,
    },
    /// Keep the fewest cells whose dropped contribution is at most `max_error` of the total.
    ErrorBudget {
        /// Allowed fraction, e.g. 0.01.
        max_error: f64,
    },
    /// Keep the `k` cells of largest contribution.
    Count {
        /// How many.
        k: usize,
    },
}

/// What a pruning kept and dropped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PruneReport {
    /// Kept cells, in increasing index order.
    pub kept: Vec<u32>,
    /// How many were dropped.
    pub dropped: usize,
    /// Estimated fraction of the blend's energy that the dropped cells carried.
    pub dropped_energy_fraction: f64,
}

/// `E_i = Σ_{object} |T°_i| + Σ_{influence} |Tˢ_i|` for every source (cell): the energy each
/// source's frames put into the region under unit radiance (the L1 norm: a bounce basis frame,
/// [`crate::bundle::BounceBasis`], has negative values; every other frame is non-negative).
/// Computed once per bundle.
pub fn cell_energy(bundle: &Bundle) -> Vec<f64> {
    let cells = bundle.sources();
    // With RGB transport a source's energy is the mean of its three planes'.
    let ch = bundle.channels();
    let mut e = vec![0.0f64; cells];
    for set in [PlaneSet::Object, PlaneSet::Unshadowed] {
        let layout = bundle.set_layout(set);
        for (t, tile) in layout.tiles.iter().enumerate() {
            for p in 0..bundle.planes() {
                e[p / ch] += (1.0 / ch as f64)
                    * match bundle.plane(set, t, p) {
                        Plane::Zero => 0.0,
                        Plane::Constant(c) => f64::from(c.abs()) * tile.len() as f64,
                        Plane::F16(v, s) => {
                            v.iter().map(|x| f64::from(x.to_f32().abs())).sum::<f64>()
                                * f64::from(s.abs())
                        }
                        Plane::F32(v, s) => {
                            v.iter().map(|x| f64::from(x.abs())).sum::<f64>() * f64::from(s.abs())
                        }
                    };
            }
        }
    }
    e
}

impl Pruning {
    /// Apply the rule to weights `r` with per-cell energies `energy`.
    ///
    /// # Panics
    /// If `r` and `energy` differ in length.
    pub fn apply(&self, r: &[Vec3], energy: &[f64]) -> PruneReport {
        assert_eq!(r.len(), energy.len(), "one energy per cell");
        let contribution: Vec<f64> = r
            .iter()
            .zip(energy)
            .map(|(c, e)| {
                let l = f64::from(luminance(*c));
                if l.is_finite() && l > 0.0 { l * e } else { 0.0 }
            })
            .collect();
        let total: f64 = contribution.iter().sum();
        let keep: Vec<bool> = match *self {
            Pruning::None => vec![true; r.len()],
            Pruning::Threshold { absolute, relative } => {
                let max = r.iter().map(|c| luminance(*c)).fold(0.0f32, f32::max);
                let t = absolute.max(relative * max);
                r.iter()
                    .map(|c| luminance(*c) >= t && luminance(*c) > 0.0)
                    .collect()
            }
            Pruning::ErrorBudget { max_error } => {
                let order = ranked(&contribution);
                let mut keep = vec![false; r.len()];
                let mut dropped = total;
                for &i in &order {
                    if dropped <= max_error * total {
                        break;
                    }
                    keep[i] = true;
                    dropped -= contribution[i];
                }
                keep
            }
            Pruning::Count { k } => {
                let mut keep = vec![false; r.len()];
                for &i in ranked(&contribution).iter().take(k) {
                    keep[i] = true;
                }
                keep
            }
        };
        let kept: Vec<u32> = (0..r.len() as u32).filter(|&i| keep[i as usize]).collect();
        let dropped_sum: f64 = (0..r.len())
            .filter(|&i| !keep[i])
            .map(|i| contribution[i])
            .sum();
        PruneReport {
            dropped: r.len() - kept.len(),
            kept,
            dropped_energy_fraction: if total > 0.0 {
                dropped_sum / total
            } else {
                0.0
            },
        }
    }
}

/// Cell indices by decreasing contribution (ties by index, so the order is deterministic).
fn ranked(contribution: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..contribution.len()).collect();
    order.sort_by(|&a, &b| contribution[b].total_cmp(&contribution[a]).then(a.cmp(&b)));
    order
}
