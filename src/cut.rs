//! The per-frame cut of a nested bundle: every coarse cell, plus the fine cells that matter most as
//! sources of their own.
//!
//! With fine weights `r_f` (the probe sampled on the fine level), fine cells are ranked by how far
//! they are from their parent's mean, `lum|r_f − mean_P r| · E_f` (`E_f` the energy of the fine frames
//! over the region), and kept until the frame budget is spent. Each coarse cell then carries the rest
//! of its children at their energy-weighted mean radiance `r̄_P`:
//!
//! ```text
//! I = Σ_P r̄_P T_P + Σ_{f ∈ kept} (r_f − r̄_P) T_f  =  Σ_kept r_f T_f + Σ_P r̄_P Σ_{f ∈ P, not kept} T_f
//! ```
//!
//! (`T_P = Σ_{f ∈ P} T_f` exactly) — exact for kept fine cells, the rest folded into their parents'
//! weights, one frame per source. The estimated error `Σ_{f ∉ kept} lum|r_f − r̄_P| E_f / Σ_f lum(r_f) E_f`
//! bounds the relative L1 error of `I`'s luminance over the region (frames are non-negative).

use crate::dome::NestedDome;
use crate::prune::luminance;
use glam::Vec3;
use serde::Serialize;

/// A cut: per-source weights and the sources to blend.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cut {
    /// Weight of every source (coarse cells first, then fine cells), for the blend.
    pub weights: Vec<Vec3>,
    /// Sources with a non-zero weight to blend (all coarse cells, then the kept fine cells).
    pub kept: Vec<u32>,
    /// Frames blended: coarse cells + kept fine cells.
    pub frames: usize,
    /// Estimated relative error (see the module docs).
    pub estimated_error: f64,
}

/// Choose the cut for `fine` weights under a budget of `frames` frames (at least the coarse cells).
/// `energy` is per source, as [`crate::prune::cell_energy`] gives it for a nested bundle.
///
/// # Panics
/// If `fine` does not have one weight per fine cell or `energy` one per source.
pub fn cut(nested: &NestedDome, fine: &[Vec3], energy: &[f64], frames: usize) -> Cut {
    let (nc, nf) = (nested.coarse().len(), nested.fine().len());
    assert_eq!(fine.len(), nf, "one weight per fine cell");
    assert_eq!(energy.len(), nc + nf, "one energy per source");
    // Rank fine cells by how far they are from their parent's mean: the error keeping them removes.
    let parent_mean: Vec<Vec3> = (0..nc as u32)
        .map(|c| {
            let kids = nested.children(c);
            kids.iter().map(|&f| fine[f as usize]).sum::<Vec3>() / kids.len() as f32
        })
        .collect();
    let gain: Vec<f64> = (0..nf)
        .map(|f| {
            let d = fine[f] - parent_mean[nested.parent(f as u32) as usize];
            f64::from(luminance(d.abs())) * energy[nc + f]
        })
        .collect();
    let total: f64 = (0..nf)
        .map(|f| f64::from(luminance(fine[f]).max(0.0)) * energy[nc + f])
        .sum();
    let mut order: Vec<usize> = (0..nf).collect();
    order.sort_by(|&a, &b| gain[b].total_cmp(&gain[a]).then(a.cmp(&b)));
    let budget = frames.saturating_sub(nc).min(nf);
    let mut is_kept = vec![false; nf];
    for &f in order.iter().take(budget) {
        if gain[f] <= 0.0 {
            break;
        }
        is_kept[f] = true;
    }
    // Each parent carries the rest of its children at their energy-weighted mean radiance, r̄_P;
    // kept children add their difference from it (the residual of the coarse frame).
    let rest_mean: Vec<Vec3> = (0..nc as u32)
        .map(|c| {
            let (mut sum, mut weight) = (glam::DVec3::ZERO, 0.0f64);
            for &f in nested.children(c) {
                if !is_kept[f as usize] {
                    let e = energy[nc + f as usize].max(1e-30);
                    sum += fine[f as usize].as_dvec3() * e;
                    weight += e;
                }
            }
            if weight > 0.0 {
                (sum / weight).as_vec3()
            } else {
                Vec3::ZERO
            }
        })
        .collect();
    let mut weights: Vec<Vec3> = rest_mean.clone();
    weights.resize(nc + nf, Vec3::ZERO);
    let mut kept: Vec<u32> = (0..nc as u32).collect();
    let mut left = 0.0f64;
    for f in 0..nf {
        let p = rest_mean[nested.parent(f as u32) as usize];
        if is_kept[f] {
            weights[nc + f] = fine[f] - p;
            kept.push((nc + f) as u32);
        } else {
            left += f64::from(luminance((fine[f] - p).abs())) * energy[nc + f];
        }
    }
    Cut {
        frames: kept.len(),
        weights,
        kept,
        estimated_error: if total > 0.0 {
            (left / total).max(0.0)
        } else {
            0.0
        },
    }
}
