//! The per-frame cut of a nested bundle: every coarse cell, plus the fine cells that matter most as
//! sources of their own.
//!
//! With fine weights `r_f` (the probe sampled on the fine level), fine cells are ranked by how far
//! they are from their parent's mean, `lum|r_f − mean_P r|`, times their frames' energy `E_f` (for a
//! frame budget: cheaper frames for the same accuracy) or times how much their frames differ from
//! an equal share of the parent's, `V_f = Σ_p |T_f(p) − T_P(p)/k²|` ([`fine_variation`]; for an
//! error budget: greedy on the bound below), and kept until the budget is spent. Each coarse cell
//! then carries the rest of its children at their mean radiance `r̄_P` (the plain mean: children have equal
//! solid angles, and it is what the coarse frame stands for — an energy-weighted mean would favour
//! the directions the ground sees over those the object's sides see):
//!
//! ```text
//! I = Σ_P r̄_P T_P + Σ_{f ∈ kept} (r_f − r̄_P) T_f  =  Σ_kept r_f T_f + Σ_P r̄_P Σ_{f ∈ P, not kept} T_f
//! ```
//!
//! (`T_P = Σ_{f ∈ P} T_f` exactly) — exact for kept fine cells, the rest folded into their parents'
//! weights, one frame per source. The error at a pixel is `Σ_{f ∉ kept} (r_f − r̄_P) T_f(p)`, and
//! since the deviations `r_f − r̄_P` of a parent's unkept children sum to zero it equals
//! `Σ (r_f − r̄_P)(T_f(p) − T_P(p)/k²)`. So the estimated error
//! `Σ_{f ∉ kept} lum|r_f − r̄_P| V_f / Σ_f lum(r_f) E_f` (`E_f` the frames' energy over the region)
//! bounds the relative L1 error of `I`'s luminance over the region — and is far tighter than the
//! same sum with `E_f`, which ignores that a parent's children mostly light the same pixels alike.
//!
//! Where the bake kept no fine level (`[bake] fine_where`), a parent's children have no frames:
//! none is ranked, the parent carries them all at `r̄_P`, and their share of the estimate uses
//! `E_P / k²` for each child — an estimate there, not a bound.

use crate::bundle::{Bundle, Plane, PlaneSet};
use crate::dome::NestedDome;
use crate::prune::luminance;
use glam::Vec3;
use serde::Serialize;

/// `V_f = Σ_p |T_f(p) − T_P(p)/k²|` for every fine cell `f` of parent `P` (`k²` children), over the
/// region's object pixels (`T°`) and influence pixels (`Tˢ`) — the sums [`crate::prune::cell_energy`]
/// weighs. It measures how much a child's frame differs from an equal share of its parent's: small
/// on open ground (only the cosine's change across the parent), large along the shadows the child
/// alone casts. Where a parent
/// has no fine level, 0. Empty for a flat bundle. One pass over the planes, once per bundle.
pub fn fine_variation(bundle: &Bundle) -> Vec<f64> {
    use rayon::prelude::*;
    let Some(nd) = bundle.nested() else {
        return Vec::new();
    };
    let (nc, nf) = (nd.coarse().len(), nd.fine().len());
    let ch = bundle.channels();
    let share = 1.0 / f64::from(nd.split() * nd.split());
    let per_parent: Vec<Vec<(u32, f64)>> = (0..nc as u32)
        .into_par_iter()
        .map(|c| {
            let kids = nd.children(c);
            let mut v = vec![0.0f64; kids.len()];
            if nd.is_refined(c) {
                for set in [PlaneSet::Object, PlaneSet::Unshadowed] {
                    let layout = bundle.set_layout(set);
                    for (t, tile) in layout.tiles.iter().enumerate() {
                        // Channel 0 of each source: the cells' frames of an RGB nested bundle
                        // hold white direct light (their planes alike; the bounced light is in
                        // sources of its own).
                        let parent = bundle.plane(set, t, ch * c as usize);
                        for (acc, &f) in v.iter_mut().zip(kids) {
                            let child = bundle.plane(set, t, ch * (nc + f as usize));
                            *acc += plane_distance(&child, &parent, share, tile.len());
                        }
                    }
                }
            }
            kids.iter().copied().zip(v).collect()
        })
        .collect();
    let mut out = vec![0.0; nf];
    for (f, v) in per_parent.into_iter().flatten() {
        out[f as usize] = v;
    }
    out
}

/// `Σ_j |a_j − s·b_j|` over a tile of `n` pixels.
fn plane_distance(a: &Plane<'_>, b: &Plane<'_>, s: f64, n: usize) -> f64 {
    match (a, b) {
        (Plane::Zero, Plane::Zero) => 0.0,
        (Plane::Zero | Plane::Constant(_), Plane::Zero | Plane::Constant(_)) => {
            (f64::from(a.get(0)) - s * f64::from(b.get(0))).abs() * n as f64
        }
        _ => (0..n)
            .map(|j| (f64::from(a.get(j)) - s * f64::from(b.get(j))).abs())
            .sum(),
    }
}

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
/// `energy` is per source, as [`crate::prune::cell_energy`] gives it for a nested bundle;
/// `variation` per fine cell, as [`fine_variation`] gives it.
///
/// # Panics
/// If `fine` or `variation` does not have one entry per fine cell, or `energy` one per source.
pub fn cut(
    nested: &NestedDome,
    fine: &[Vec3],
    energy: &[f64],
    variation: &[f64],
    frames: usize,
) -> Cut {
    cut_ranked(nested, fine, energy, variation, frames, Rank::Energy)
}

/// What the cut ranks fine cells by (the estimate is the same bound either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rank {
    /// `lum|r_f − mean_P| · E_f`: for a frame budget. At 400 frames on the demo it is as accurate
    /// as ranking by the bound, and reads 21 % fewer bytes (it favours cells whose frames are
    /// constant on open ground over cells casting shadows, whose frames are dense).
    Energy,
    /// `lum|r_f − mean_P| · V_f`: greedy on the bound itself, for an error budget (fewest frames).
    Variation,
}

fn cut_ranked(
    nested: &NestedDome,
    fine: &[Vec3],
    energy: &[f64],
    variation: &[f64],
    frames: usize,
    rank: Rank,
) -> Cut {
    let (nc, nf) = (nested.coarse().len(), nested.fine().len());
    assert_eq!(fine.len(), nf, "one weight per fine cell");
    assert_eq!(energy.len(), nc + nf, "one energy per source");
    assert_eq!(variation.len(), nf, "one variation per fine cell");
    // Rank fine cells by how far they are from their parent's mean: the error keeping them removes.
    let parent_mean: Vec<Vec3> = (0..nc as u32)
        .map(|c| {
            let kids = nested.children(c);
            kids.iter().map(|&f| fine[f as usize]).sum::<Vec3>() / kids.len() as f32
        })
        .collect();
    // A child's energy: its frames', or an equal share of its parent's where it has none.
    let children = (nf / nc.max(1)).max(1) as f64;
    let child_energy = |f: usize| {
        let p = nested.parent(f as u32);
        if nested.is_refined(p) {
            energy[nc + f]
        } else {
            energy[p as usize] / children
        }
    };
    let gain: Vec<f64> = (0..nf)
        .map(|f| {
            let p = nested.parent(f as u32);
            if !nested.is_refined(p) {
                return 0.0;
            }
            let d = fine[f] - parent_mean[p as usize];
            f64::from(luminance(d.abs()))
                * match rank {
                    Rank::Energy => energy[nc + f],
                    Rank::Variation => variation[f],
                }
        })
        .collect();
    let total: f64 = (0..nf)
        .map(|f| f64::from(luminance(fine[f]).max(0.0)) * child_energy(f))
        .sum();
    let mut order: Vec<usize> = (0..nf).collect();
    let budget = frames.saturating_sub(nc).min(nf);
    // Only the `budget` largest gains are needed, in any order: a selection, not a sort.
    let by_gain = |a: &usize, b: &usize| gain[*b].total_cmp(&gain[*a]).then(a.cmp(b));
    if budget > 0 && budget < nf {
        order.select_nth_unstable_by(budget - 1, by_gain);
    }
    let mut is_kept = vec![false; nf];
    for &f in order.iter().take(budget) {
        // A child at its parent's mean gains nothing as a source of its own.
        is_kept[f] = gain[f] > 0.0;
    }
    // Each parent carries the rest of its children at their mean radiance, r̄_P; kept children add
    // their difference from it (the residual of the coarse frame).
    let rest_mean: Vec<Vec3> = (0..nc as u32)
        .map(|c| {
            let (mut sum, mut count) = (glam::DVec3::ZERO, 0u32);
            for &f in nested.children(c) {
                if !is_kept[f as usize] {
                    sum += fine[f as usize].as_dvec3();
                    count += 1;
                }
            }
            if count > 0 {
                (sum / f64::from(count)).as_vec3()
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
            // Σ_{f ∉ kept} (r_f − r̄_P) = 0 within each parent, so the error at a pixel is
            // Σ (r_f − r̄_P)(T_f − T_P/k²): bounded by the variation where the child has frames.
            let weight = if nested.is_refined(nested.parent(f as u32)) {
                variation[f]
            } else {
                child_energy(f)
            };
            left += f64::from(luminance((fine[f] - p).abs())) * weight;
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

/// The cut with the fewest frames whose [`Cut::estimated_error`] is at most `max_error`: a budget
/// in error instead of frames. With every fine cell kept the estimate is 0, so such a cut exists —
/// unless some coarse cells have no fine level (`fine_where`): their share of the estimate stays,
/// and if it alone exceeds `max_error` the cut with every refined child kept is returned (its
/// `estimated_error` then says by how much the budget is missed).
///
/// # Panics
/// As [`cut`].
pub fn cut_within_error(
    nested: &NestedDome,
    fine: &[Vec3],
    energy: &[f64],
    variation: &[f64],
    max_error: f64,
) -> Cut {
    let nc = nested.coarse().len();
    let fits = |c: &Cut| c.estimated_error <= max_error;
    let first = cut_ranked(nested, fine, energy, variation, nc, Rank::Variation);
    if fits(&first) {
        return first;
    }
    // Children of coarse cells without a fine level are never kept: more frames than the refined
    // children cannot change the cut.
    let most = nc + nested.refined_count() * (nested.split() * nested.split()) as usize;
    let best = cut_ranked(nested, fine, energy, variation, most, Rank::Variation);
    if !fits(&best) {
        return best;
    }
    // Bisect on the frame count, keeping `cut(lo)` over the budget and `cut(hi)` within it. The
    // estimate is not strictly monotone in the frames (a kept child moves its parent's mean), so
    // this finds a smallest count whose one-less misses the budget, not always the global smallest.
    let (mut lo, mut hi) = (nc, most);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if fits(&cut_ranked(
            nested,
            fine,
            energy,
            variation,
            mid,
            Rank::Variation,
        )) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    cut_ranked(nested, fine, energy, variation, hi, Rank::Variation)
}
