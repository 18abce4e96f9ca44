//! A low-rank basis of a nested bundle's bounce frames (`[bake] bounce_basis`).
//!
//! The bounce sources of a nested bundle ([`super::NestedMeta::bounce`]) hold, per coarse cell
//! `P`, the light of `P` that reaches a pixel after a diffuse bounce, `B_P`. Bounced light varies
//! slowly with the light's direction, so the `n` frames are close to a space of few dimensions.
//! With `B` the `n × N` matrix of the frames (every pixel, channel and plane set a column), its
//! Gram matrix `G = B Bᵀ = U Λ Uᵀ` gives the best rank-`k` approximation
//!
//! ```text
//! B ≈ U_k U_kᵀ B = U_k V,   V_j = Σ_P U_Pj B_P   (the basis frames, stored as k sources)
//! ```
//!
//! so a blend `Σ_P w_P B_P ≈ Σ_j (Σ_P U_Pj w_P) V_j`: the live update blends `k` frames, with
//! weights mixed from the `n` coarse cells' ([`BounceBasis::mix`]). The plane sets enter `G`
//! each divided by its own trace (the object's light and the shadow's change are both kept, not
//! only the larger), and `k` is the fewest whose discarded share of that normalized energy,
//! square-rooted, is at most the asked residual: `√(Σ_{j>k} λ_j / Σ λ_j) ≤ ε`, the relative
//! Frobenius error of the approximated frames. The discarded directions hold the bake's noise as
//! well as signal, which truncation removes with it.

use super::{BakedFrames, EncodedSet, PlaneEntry, PlaneKind, Precision, Region};
use half::f16;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Most coarse cells a basis is computed for (an `n × n` eigen-decomposition, `O(n³)`).
pub const MAX_BASIS_CELLS: usize = 4096;

/// The basis a bundle's bounce sources were replaced by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BounceBasis {
    /// Basis frames stored (the bundle's bounce sources), `k`.
    pub rank: u32,
    /// `U_Pj` at `mix[j·n + P]`, `k × n` row-major: coarse cell `P`'s coordinate on basis frame
    /// `j` (orthonormal rows).
    pub mix: Vec<f32>,
    /// `√(Σ_{j>k} λ_j / Σ λ_j)` of the normalized Gram matrix: the relative error of the frames.
    pub residual: f32,
}

impl BounceBasis {
    /// The weights of the basis frames for coarse-cell weights `w` (one per coarse cell):
    /// `m_j = Σ_P U_Pj w_P`.
    ///
    /// # Panics
    /// If `w` does not have one weight per coarse cell.
    pub fn mix<T>(&self, w: &[T]) -> Vec<T>
    where
        T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
    {
        let k = self.rank as usize;
        assert_eq!(w.len() * k, self.mix.len(), "one weight per coarse cell");
        (0..k)
            .map(|j| {
                let row = &self.mix[j * w.len()..(j + 1) * w.len()];
                row.iter()
                    .zip(w)
                    .fold(T::default(), |acc, (&u, &x)| acc + x * u)
            })
            .collect()
    }
}

/// The values of plane `p` of tile `t` (pixels `len`) of an encoded set, as transport.
fn decode(
    set: &EncodedSet,
    planes: usize,
    t: usize,
    p: usize,
    len: usize,
    prec: Precision,
) -> Option<Vec<f32>> {
    let e = set.entries[t * planes + p];
    match e.kind {
        PlaneKind::Zero => None,
        PlaneKind::Constant => Some(vec![e.scale; len]),
        PlaneKind::Dense => {
            let at = e.offset as usize;
            Some(match prec {
                Precision::F16 => set.data[2 * at..2 * (at + len)]
                    .chunks_exact(2)
                    .map(|b| f16::from_le_bytes([b[0], b[1]]).to_f32() * e.scale)
                    .collect(),
                Precision::F32 => set.data[4 * at..4 * (at + len)]
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]) * e.scale)
                    .collect(),
            })
        }
    }
}

/// The bounce planes of one tile: `[source][channel]`, `None` for a zero plane.
type TilePlanes = Vec<[Option<Vec<f32>>; 3]>;

fn bounce_planes(
    set: &EncodedSet,
    planes: usize,
    t: usize,
    bounce: std::ops::Range<usize>,
    len: usize,
    prec: Precision,
) -> TilePlanes {
    bounce
        .map(|s| [0, 1, 2].map(|c| decode(set, planes, t, 3 * s + c, len, prec)))
        .collect()
}

/// Replace the bounce sources `first..first + n` of RGB `frames` (the last sources) by the
/// fewest basis frames whose relative residual is at most `max_residual` (at least one), and
/// return the basis. `tile` is the bake's storage block.
///
/// # Panics
/// If the frames are not RGB, the bounce sources are not the last `n`, or `n` exceeds
/// [`MAX_BASIS_CELLS`].
pub fn compress_bounce(
    frames: &mut BakedFrames,
    tile: (u32, u32),
    first: usize,
    n: usize,
    max_residual: f64,
    prec: Precision,
) -> BounceBasis {
    let _span = tracing::info_span!("bounce_basis", n).entered();
    assert_eq!(frames.channels, 3, "bounce sources are RGB");
    assert_eq!(first + n, frames.cells, "the bounce sources come last");
    assert!(n <= MAX_BASIS_CELLS, "{n} bounce sources");
    let region = Region::from_class_map(&frames.class_map, frames.width, frames.height, tile);
    let planes = 3 * frames.cells;
    let layout = |s: usize| match s {
        0 => &region.object,
        _ => &region.influence,
    };
    // The Gram matrix of each set, over its tiles (in parallel) and channels.
    let mut gram = vec![0.0f64; n * n];
    for (s, set) in frames.sets.iter().enumerate() {
        let tiles = &layout(s).tiles;
        let g = (0..tiles.len())
            .into_par_iter()
            .fold(
                || vec![0.0f64; n * n],
                |mut g, t| {
                    let b = bounce_planes(set, planes, t, first..first + n, tiles[t].len(), prec);
                    for c in 0..3 {
                        for i in 0..n {
                            let Some(x) = &b[i][c] else { continue };
                            for j in 0..=i {
                                let Some(y) = &b[j][c] else { continue };
                                let d: f32 = x.iter().zip(y).map(|(a, b)| a * b).sum();
                                g[i * n + j] += f64::from(d);
                            }
                        }
                    }
                    g
                },
            )
            .reduce(
                || vec![0.0f64; n * n],
                |mut a, b| {
                    a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                    a
                },
            );
        let trace: f64 = (0..n).map(|i| g[i * n + i]).sum();
        if trace > 0.0 {
            for i in 0..n {
                for j in 0..=i {
                    gram[i * n + j] += g[i * n + j] / trace;
                }
            }
        }
    }
    for i in 0..n {
        for j in 0..i {
            gram[j * n + i] = gram[i * n + j];
        }
    }
    let eig = nalgebra::SymmetricEigen::new(nalgebra::DMatrix::from_row_slice(n, n, &gram));
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let lambda: Vec<f64> = order.iter().map(|&j| eig.eigenvalues[j].max(0.0)).collect();
    let total: f64 = lambda.iter().sum();
    // The fewest k whose discarded share is within the residual asked for.
    let residual_of = |k: usize| -> f64 {
        if total <= 0.0 {
            return 0.0;
        }
        (lambda[k..].iter().sum::<f64>() / total).max(0.0).sqrt()
    };
    let k = (1..=n)
        .find(|&k| residual_of(k) <= max_residual)
        .unwrap_or(n);
    let mix: Vec<f32> = (0..k)
        .flat_map(|j| (0..n).map(move |p| (j, p)))
        .map(|(j, p)| eig.eigenvectors[(p, order[j])] as f32)
        .collect();
    let basis = BounceBasis {
        rank: k as u32,
        mix,
        residual: residual_of(k) as f32,
    };
    // Re-encode each set: the cells' planes as they were (shared planes still shared), then the
    // k basis frames.
    for s in 0..3 {
        let tiles = layout(s).tiles.clone();
        let old = std::mem::take(&mut frames.sets[s]);
        let parts: Vec<EncodedSet> = (0..tiles.len())
            .into_par_iter()
            .map(|t| {
                let len = tiles[t].len();
                let mut out = EncodedSet::default();
                copy_planes(&old, planes, t, 3 * first, len, prec, &mut out);
                let b = bounce_planes(&old, planes, t, first..first + n, len, prec);
                let mut values = vec![0.0f32; len * 3 * k];
                for (j, row) in basis.mix.chunks_exact(n).enumerate() {
                    for (p, &u) in row.iter().enumerate() {
                        for c in 0..3 {
                            let Some(x) = &b[p][c] else { continue };
                            for (px, &v) in x.iter().enumerate() {
                                values[px * 3 * k + 3 * j + c] += u * v;
                            }
                        }
                    }
                }
                let mut tail = EncodedSet::default();
                if len > 0 {
                    tail.push_tile(&values, 3 * k, 3, prec);
                } else {
                    tail.entries = vec![
                        PlaneEntry {
                            kind: PlaneKind::Zero,
                            scale: 0.0,
                            offset: 0,
                        };
                        3 * k
                    ];
                }
                out.append(tail);
                out
            })
            .collect();
        let mut set = EncodedSet::default();
        for p in parts {
            set.append(p);
        }
        frames.sets[s] = set;
    }
    frames.cells = first + k;
    basis
}

/// Copy planes `0..count` of tile `t` of `old` into `out`, values included; a plane that shared
/// the previous plane's values (same dense offset) shares them again.
fn copy_planes(
    old: &EncodedSet,
    planes: usize,
    t: usize,
    count: usize,
    len: usize,
    prec: Precision,
    out: &mut EncodedSet,
) {
    let bytes = match prec {
        Precision::F16 => 2,
        Precision::F32 => 4,
    };
    let mut previous: Option<(u64, u64)> = None;
    for p in 0..count {
        let e = old.entries[t * planes + p];
        if e.kind != PlaneKind::Dense {
            out.entries.push(e);
            continue;
        }
        let offset = match previous {
            Some((from, to)) if from == e.offset => to,
            _ => {
                let at = e.offset as usize * bytes;
                out.data.extend_from_slice(&old.data[at..at + len * bytes]);
                let to = out.values;
                out.values += len as u64;
                to
            }
        };
        previous = Some((e.offset, offset));
        out.entries.push(PlaneEntry { offset, ..e });
    }
}
