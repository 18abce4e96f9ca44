//! The per-frame cut of a nested bundle: every coarse cell, plus the fine cells that matter most as
//! sources of their own.
//!
//! With fine weights `r_f` (the probe sampled on the fine level) and each coarse cell's mean of its
//! children `r_P = mean_{f ∈ P} r_f` (children have equal solid angles), the blend is
//!
//! ```text
//! I = Σ_P r_P T_P + Σ_{f ∈ kept} (r_f − r_P) T_f        (T_P = Σ_{f ∈ P} T_f exactly)
//! ```
//!
//! — exact for kept fine cells; every other fine cell is rendered at its parent's mean (its residual
//! folded into the parent), at one frame per source. Fine cells are kept in order of the error they
//! remove, `c_f = lum|r_f − r_P| · E_f` (`E_f` the energy of the fine frames over the region), until
//! the frame budget is spent. The estimated error is `Σ_{f ∉ kept} c_f / Σ_f lum(r_f) E_f`, an upper
//! bound of the relative L1 error of `I` over the region (frames are non-negative).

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
    let mut weights: Vec<Vec3> = parent_mean.clone();
    weights.resize(nc + nf, Vec3::ZERO);
    let mut kept: Vec<u32> = (0..nc as u32).collect();
    let mut fine_kept: Vec<u32> = Vec::with_capacity(budget);
    for &f in order.iter().take(budget) {
        if gain[f] <= 0.0 {
            break;
        }
        weights[nc + f] = fine[f] - parent_mean[nested.parent(f as u32) as usize];
        fine_kept.push((nc + f) as u32);
    }
    fine_kept.sort_unstable();
    let removed: f64 = fine_kept.iter().map(|&s| gain[s as usize - nc]).sum();
    let left: f64 = gain.iter().sum::<f64>() - removed;
    kept.extend(fine_kept);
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
