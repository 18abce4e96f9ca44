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

use super::{BakedFrames, BounceBasis, EncodedSet, PlaneEntry, PlaneKind, Precision, Region};
use half::f16;
use rayon::prelude::*;

/// Most coarse cells a basis is computed for (an `n × n` eigen-decomposition, `O(n³)`).
pub const MAX_BASIS_CELLS: usize = 4096;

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
    let at = Bounce {
        planes: 3 * frames.cells,
        first,
        n,
        prec,
    };
    let layouts = [&region.object, &region.influence, &region.influence];
    let mut gram = vec![0.0f64; n * n];
    for (set, layout) in frames.sets.iter().zip(layouts) {
        let g = at.gram(set, &layout.tiles);
        let trace: f64 = (0..n).map(|i| g[i * n + i]).sum();
        if trace > 0.0 {
            gram.iter_mut().zip(&g).for_each(|(a, b)| *a += b / trace);
        }
    }
    let basis = truncated_basis(&gram, n, max_residual);
    for (set, layout) in frames.sets.iter_mut().zip(layouts) {
        let old = std::mem::take(set);
        *set = at.reencode(&old, &layout.tiles, &basis);
    }
    frames.cells = first + basis.rank as usize;
    basis
}

/// Where a bundle's bounce sources are: planes per tile, the first bounce source, how many, and
/// the precision of the values.
struct Bounce {
    planes: usize,
    first: usize,
    n: usize,
    prec: Precision,
}

impl Bounce {
    /// The bounce planes of tile `t` (`len` pixels) of `set`.
    fn tile(&self, set: &EncodedSet, t: usize, len: usize) -> TilePlanes {
        bounce_planes(
            set,
            self.planes,
            t,
            self.first..self.first + self.n,
            len,
            self.prec,
        )
    }

    /// `G_PQ = Σ_{tiles, channels, pixels} B_P B_Q` over one set's `tiles` (in parallel), `n × n`
    /// row-major, symmetric.
    fn gram(&self, set: &EncodedSet, tiles: &[std::ops::Range<usize>]) -> Vec<f64> {
        let n = self.n;
        let mut g = (0..tiles.len())
            .into_par_iter()
            .fold(
                || vec![0.0f64; n * n],
                |mut g, t| {
                    let b = self.tile(set, t, tiles[t].len());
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
        for i in 0..n {
            for j in 0..i {
                g[j * n + i] = g[i * n + j];
            }
        }
        g
    }

    /// `old` with its bounce planes replaced by the basis frames `V_j = Σ_P U_Pj B_P`: per tile
    /// the cells' planes as they were (shared planes still shared), then the `k` frames.
    fn reencode(
        &self,
        old: &EncodedSet,
        tiles: &[std::ops::Range<usize>],
        basis: &BounceBasis,
    ) -> EncodedSet {
        let (n, k) = (self.n, basis.rank as usize);
        let parts: Vec<EncodedSet> = (0..tiles.len())
            .into_par_iter()
            .map(|t| {
                let len = tiles[t].len();
                let mut out = EncodedSet::default();
                copy_planes(
                    old,
                    self.planes,
                    t,
                    3 * self.first,
                    len,
                    self.prec,
                    &mut out,
                );
                let b = self.tile(old, t, len);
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
                    tail.push_tile(&values, 3 * k, 3, self.prec);
                } else {
                    let zero = PlaneEntry {
                        kind: PlaneKind::Zero,
                        scale: 0.0,
                        offset: 0,
                    };
                    tail.entries = vec![zero; 3 * k];
                }
                out.append(tail);
                out
            })
            .collect();
        let mut set = EncodedSet::default();
        for p in parts {
            set.append(p);
        }
        set
    }
}

/// The basis of the normalized Gram matrix `gram` (`n × n`, symmetric): its eigenvectors in
/// decreasing eigenvalue, the fewest `k ≥ 1` whose discarded share `√(Σ_{j≥k} λ_j / Σ λ_j)` is at
/// most `max_residual`.
fn truncated_basis(gram: &[f64], n: usize, max_residual: f64) -> BounceBasis {
    let eig = nalgebra::SymmetricEigen::new(nalgebra::DMatrix::from_row_slice(n, n, gram));
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let lambda: Vec<f64> = order.iter().map(|&j| eig.eigenvalues[j].max(0.0)).collect();
    let total: f64 = lambda.iter().sum();
    let residual_of = |k: usize| -> f64 {
        if total <= 0.0 {
            return 0.0;
        }
        (lambda[k..].iter().sum::<f64>() / total).max(0.0).sqrt()
    };
    let k = (1..=n)
        .find(|&k| residual_of(k) <= max_residual)
        .unwrap_or(n);
    BounceBasis {
        rank: k as u32,
        mix: (0..k)
            .flat_map(|j| (0..n).map(move |p| (j, p)))
            .map(|(j, p)| eig.eigenvectors[(p, order[j])] as f32)
            .collect(),
        residual: residual_of(k) as f32,
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames that span two dimensions exactly: rank 2 at any residual, its residual 0, the rows
    /// orthonormal and spanning the frames (each frame's projection on them is itself); asking
    /// for less than the second direction's share keeps one.
    #[test]
    fn the_basis_of_frames_of_rank_two() {
        let n = 5;
        // B_P = a_P X + b_P Y, X ⊥ Y, |X|² = 4, |Y|² = 1: G = 4 a aᵀ + b bᵀ.
        let (a, b) = ([1.0, 2.0, 0.5, 0.0, 1.0], [0.0, 1.0, -1.0, 2.0, 0.5]);
        let gram: Vec<f64> = (0..n * n)
            .map(|i| 4.0 * a[i / n] * a[i % n] + b[i / n] * b[i % n])
            .collect();
        let basis = truncated_basis(&gram, n, 1e-6);
        assert_eq!(basis.rank, 2);
        assert!(basis.residual < 1e-6, "{}", basis.residual);
        // a and b lie in the rows' span: their projections on the two rows keep their norms.
        let (ra, rb) = (&basis.mix[..n], &basis.mix[n..]);
        let proj = |v: &[f64]| -> f64 {
            let x: f64 = ra.iter().zip(v).map(|(u, v)| f64::from(*u) * v).sum();
            let y: f64 = rb.iter().zip(v).map(|(u, v)| f64::from(*u) * v).sum();
            x * x + y * y
        };
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        assert!((proj(&a) - norm(&a)).abs() < 1e-5);
        assert!((proj(&b) - norm(&b)).abs() < 1e-5);
        let dot: f32 = (0..n).map(|p| basis.mix[p] * basis.mix[n + p]).sum();
        assert!(dot.abs() < 1e-6, "{dot}");
        // The second direction's share of the energy is small but not zero: a residual above it
        // keeps one frame, below it two.
        let lambda2 = {
            let e = nalgebra::SymmetricEigen::new(nalgebra::DMatrix::from_row_slice(n, n, &gram));
            let mut v: Vec<f64> = e.eigenvalues.iter().copied().collect();
            v.sort_by(|x, y| y.total_cmp(x));
            v[1] / (v[0] + v[1])
        };
        assert_eq!(truncated_basis(&gram, n, 1.01 * lambda2.sqrt()).rank, 1);
        assert_eq!(truncated_basis(&gram, n, 0.99 * lambda2.sqrt()).rank, 2);
    }

    /// Weights mix as `m_j = Σ_P U_Pj w_P`.
    #[test]
    fn weights_mix_through_the_rows() {
        let basis = BounceBasis {
            rank: 2,
            mix: vec![1.0, 0.0, 0.0, 0.6, 0.8, 0.0],
            residual: 0.0,
        };
        assert_eq!(
            basis.mix(&[2.0f32, 3.0, 5.0]),
            vec![2.0, 0.6 * 2.0 + 0.8 * 3.0]
        );
    }
}
