//! The fast CPU blend: tiles in parallel (rayon), kept cells only, f16 → f32 conversion of whole planes
//! (hardware F16C where the CPU has it, through `half`), f32 accumulation into a tile-sized buffer.
//!
//! Per tile and kept cell `i` with weight `r_i`: a zero plane is skipped, a constant plane adds
//! `r_i·c` once for the whole tile, a dense plane adds `(r_i·scale)·v_j` to every pixel `j`. Tested
//! against [`super::reference`].

use super::BlendSums;
use crate::bundle::{Bundle, Plane, PlaneSet};
use glam::Vec3;
use half::slice::HalfFloatSliceExt;
use rayon::prelude::*;

/// Blend the kept cells of `bundle` with weights `r` into `out` (resized as needed; reuse it across
/// frames so that steady state allocates only the per-thread scratch). Returns the bytes of plane data
/// read.
///
/// # Panics
/// If `r.len()` differs from the bundle's cell count or a kept index is out of range.
pub fn blend_into(bundle: &Bundle, r: &[Vec3], kept: &[u32], out: &mut BlendSums) -> u64 {
    let _span = tracing::debug_span!("blend", kept = kept.len()).entered();
    assert_eq!(r.len(), bundle.dome().len(), "one weight per cell");
    assert!(
        kept.iter().all(|&i| (i as usize) < r.len()),
        "kept cell out of range"
    );
    let mut bytes = 0;
    for (set, buf) in [
        (PlaneSet::Object, &mut out.object),
        (PlaneSet::Unshadowed, &mut out.unshadowed),
        (PlaneSet::Shadow, &mut out.shadow),
    ] {
        bytes += blend_set(bundle, set, r, kept, buf);
    }
    bytes
}

/// Dense planes added per pass over a tile's accumulators.
const GROUP: usize = 4;

/// Per-thread buffers: the tile's accumulators (one array per channel) and converted plane values.
#[derive(Default)]
struct Scratch {
    acc: [Vec<f32>; 3],
    values: [Vec<f32>; GROUP],
}

impl Scratch {
    /// `acc_c[j] += Σ_g weights[g]_c · values[g][j]` for the first `count` slots.
    fn accumulate(&mut self, weights: &[Vec3; GROUP], count: usize) {
        let n = self.acc[0].len();
        let v = &self.values;
        for (c, acc) in self.acc.iter_mut().enumerate() {
            let w: [f32; GROUP] = std::array::from_fn(|g| weights[g][c]);
            match count {
                0 => {}
                GROUP => {
                    let (v0, v1, v2, v3) = (&v[0][..n], &v[1][..n], &v[2][..n], &v[3][..n]);
                    for j in 0..n {
                        acc[j] += w[0] * v0[j] + w[1] * v1[j] + w[2] * v2[j] + w[3] * v3[j];
                    }
                }
                _ => {
                    for g in 0..count {
                        for (a, x) in acc.iter_mut().zip(&v[g][..n]) {
                            *a += w[g] * x;
                        }
                    }
                }
            }
        }
    }
}

fn blend_set(
    bundle: &Bundle,
    set: PlaneSet,
    r: &[Vec3],
    kept: &[u32],
    out: &mut Vec<[f32; 3]>,
) -> u64 {
    let layout = bundle.set_layout(set);
    let mut keep = vec![false; r.len()];
    for &i in kept {
        keep[i as usize] = true;
    }
    out.clear();
    out.resize(layout.len(), [0.0; 3]);
    // Split the output at tile boundaries so each tile owns its slice.
    let mut slices = Vec::with_capacity(layout.tiles.len());
    let mut rest: &mut [[f32; 3]] = out;
    for tile in &layout.tiles {
        let (head, tail) = rest.split_at_mut(tile.len());
        slices.push(head);
        rest = tail;
    }
    slices
        .into_par_iter()
        .enumerate()
        .map_init(Scratch::default, |scratch, (t, out)| {
            let n = out.len();
            for a in scratch.acc.iter_mut() {
                a.clear();
                a.resize(n, 0.0);
            }
            let mut constant = Vec3::ZERO;
            let mut bytes = 0u64;
            // Dense planes are converted into GROUP slots and added GROUP at a time, so each pass
            // over the accumulators (loads and stores) serves GROUP planes.
            let mut pending = 0usize;
            let mut weights = [Vec3::ZERO; GROUP];
            for &i in bundle.nonzero_cells(set, t) {
                if !keep[i as usize] {
                    continue;
                }
                let w = r[i as usize];
                let plane = bundle.plane(set, t, i as usize);
                bytes += plane.bytes() as u64;
                let slot = &mut scratch.values[pending];
                slot.resize(n, 0.0);
                match plane {
                    Plane::Zero => continue,
                    Plane::Constant(c) => {
                        constant += w * c;
                        continue;
                    }
                    Plane::F16(v, s) => {
                        v.convert_to_f32_slice(slot);
                        weights[pending] = w * s;
                    }
                    Plane::F32(v, s) => {
                        slot.copy_from_slice(v);
                        weights[pending] = w * s;
                    }
                }
                pending += 1;
                if pending == GROUP {
                    scratch.accumulate(&weights, GROUP);
                    pending = 0;
                }
            }
            scratch.accumulate(&weights, pending);
            let acc = &scratch.acc;
            for (j, o) in out.iter_mut().enumerate() {
                *o = [
                    acc[0][j] + constant.x,
                    acc[1][j] + constant.y,
                    acc[2][j] + constant.z,
                ];
            }
            bytes
        })
        .sum()
}
