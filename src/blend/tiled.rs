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

fn blend_set(
    bundle: &Bundle,
    set: PlaneSet,
    r: &[Vec3],
    kept: &[u32],
    out: &mut Vec<[f32; 3]>,
) -> u64 {
    let layout = bundle.set_layout(set);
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
        .map_init(Vec::new, |scratch: &mut Vec<f32>, (t, acc)| {
            let mut constant = Vec3::ZERO;
            let mut bytes = 0u64;
            for &i in kept {
                let w = r[i as usize];
                let plane = bundle.plane(set, t, i as usize);
                bytes += plane.bytes() as u64;
                let (values, scale): (&[f32], f32) = match plane {
                    Plane::Zero => continue,
                    Plane::Constant(c) => {
                        constant += w * c;
                        continue;
                    }
                    Plane::F16(v, s) => {
                        scratch.resize(v.len(), 0.0);
                        v.convert_to_f32_slice(scratch);
                        (scratch.as_slice(), s)
                    }
                    Plane::F32(v, s) => (v, s),
                };
                let ws = w * scale;
                for (a, &x) in acc.iter_mut().zip(values) {
                    a[0] += ws.x * x;
                    a[1] += ws.y * x;
                    a[2] += ws.z * x;
                }
            }
            if constant != Vec3::ZERO {
                for a in acc.iter_mut() {
                    a[0] += constant.x;
                    a[1] += constant.y;
                    a[2] += constant.z;
                }
            }
            bytes
        })
        .sum()
}
