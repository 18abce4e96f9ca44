//! The fast CPU blend: tiles in parallel (rayon), kept non-zero planes only, f16 planes read in place by
//! the [`super::kernel`] (F16C + FMA where the CPU has them), each block of pixels summed over all of
//! the tile's planes in registers and written once.
//!
//! Per tile and kept cell `i` with weight `r_i`: a zero plane is skipped, a constant plane adds
//! `r_i·c` once for the whole tile, a dense plane adds `(r_i·scale)·v_j` to every pixel `j` (planes
//! that share their stored values, the white light of an RGB bundle, once with their weights
//! summed). Tested against [`super::reference`].

use super::BlendSums;
use super::kernel::Kernel;
use crate::bundle::{Bundle, Plane, PlaneSet};
use glam::Vec3;
use half::f16;
use rayon::prelude::*;

/// Blend the kept cells of `bundle` with weights `r` into `out` (resized as needed; reuse it across
/// frames so that steady state allocates only the per-thread scratch). Returns the bytes of plane data
/// read.
///
/// # Panics
/// If `r.len()` differs from the bundle's cell count or a kept index is out of range.
pub fn blend_into(bundle: &Bundle, r: &[Vec3], kept: &[u32], out: &mut BlendSums) -> u64 {
    blend_impl(bundle, r, kept, out, false)
}

/// `out += Σ_{i ∈ kept} r_i T_i`: add the kept cells' frames, weighted, to blends already in `out`
/// (which must come from this bundle). The incremental update of [`super::temporal`].
///
/// # Panics
/// As [`blend_into`], and if `out` does not have the bundle's set sizes.
pub fn blend_add(bundle: &Bundle, r: &[Vec3], kept: &[u32], out: &mut BlendSums) -> u64 {
    assert_eq!(
        out.object.len(),
        bundle.set_layout(PlaneSet::Object).len(),
        "blend_add needs a blend of this bundle"
    );
    assert_eq!(
        out.unshadowed.len(),
        bundle.set_layout(PlaneSet::Unshadowed).len()
    );
    assert_eq!(out.shadow.len(), bundle.set_layout(PlaneSet::Shadow).len());
    blend_impl(bundle, r, kept, out, true)
}

fn blend_impl(bundle: &Bundle, r: &[Vec3], kept: &[u32], out: &mut BlendSums, add: bool) -> u64 {
    let _span = tracing::debug_span!("blend", kept = kept.len(), add).entered();
    assert_eq!(r.len(), bundle.sources(), "one weight per source");
    assert!(
        kept.iter().all(|&i| (i as usize) < r.len()),
        "kept cell out of range"
    );
    // RGB transport: one weight per plane, masked to its channel (scalar transport: as given).
    let expanded = bundle.plane_weights(r, kept);
    let (r, kept) = match &expanded {
        Some((w, k)) => (w.as_slice(), k.as_slice()),
        None => (r, kept),
    };
    let mut keep = vec![false; r.len()];
    for &i in kept {
        keep[i as usize] = true;
    }
    // Ascending, like the tiles' non-zero lists, so both walks sum in the same order.
    let mut sorted = kept.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    // One job per (set, tile), all three sets in one parallel pass (one barrier, better balance);
    // each job owns its tile's slice of the output.
    let mut jobs = Vec::new();
    for (set, buf) in [
        (PlaneSet::Object, &mut out.object),
        (PlaneSet::Unshadowed, &mut out.unshadowed),
        (PlaneSet::Shadow, &mut out.shadow),
    ] {
        let layout = bundle.set_layout(set);
        // Every element is overwritten (the tiles cover the set), so only the length matters.
        buf.resize(layout.len(), [0.0; 3]);
        let mut rest: &mut [[f32; 3]] = buf;
        for (t, tile) in layout.tiles.iter().enumerate() {
            let (head, tail) = rest.split_at_mut(tile.len());
            jobs.push((set, t, head));
            rest = tail;
        }
    }
    let kernel = Kernel::get();
    jobs.into_par_iter()
        // Sized once per worker for the most planes a tile can gather (every kept plane), so that
        // a blend allocates a fixed two buffers per worker task, not one per doubling.
        .map_init(
            || Scratch::with_capacity(sorted.len()),
            |scratch, (set, t, out)| {
                let cells = Cells {
                    keep: &keep,
                    kept: &sorted,
                };
                blend_tile(bundle, set, t, r, cells, kernel, scratch, out, add)
            },
        )
        .sum()
}

/// The kept cells, as a mask and as an ascending list.
#[derive(Clone, Copy)]
struct Cells<'a> {
    keep: &'a [bool],
    kept: &'a [u32],
}

/// Per-thread buffers: the tile's dense f16 planes and their weights, gathered before one kernel
/// pass.
struct Scratch<'a> {
    planes: Vec<&'a [f16]>,
    weights: Vec<[f32; 3]>,
    /// The planes' slots in the tile's blocked values ([`super::blocked`]), when there are some.
    slots: Vec<u32>,
    /// An f32 bundle's dense planes and their weights.
    wide: Vec<(&'a [f32], Vec3)>,
}

impl Scratch<'_> {
    fn with_capacity(planes: usize) -> Self {
        Self {
            planes: Vec::with_capacity(planes),
            weights: Vec::with_capacity(planes),
            slots: Vec::with_capacity(planes),
            wide: Vec::new(),
        }
    }
}

/// Blend one tile of one set into `out`; returns the plane bytes read.
///
/// The tile's kept planes are gathered first (constants summed, planes that share stored values
/// joined), then the dense f16 ones go to the kernel in one call: each of their values is read once
/// and `out` is written once.
#[allow(clippy::too_many_arguments)]
fn blend_tile<'a>(
    bundle: &'a Bundle,
    set: PlaneSet,
    t: usize,
    r: &[Vec3],
    cells: Cells<'_>,
    kernel: Kernel,
    scratch: &mut Scratch<'a>,
    out: &mut [[f32; 3]],
    add: bool,
) -> u64 {
    let (planes, weights, wide) = (&mut scratch.planes, &mut scratch.weights, &mut scratch.wide);
    let slots = &mut scratch.slots;
    planes.clear();
    weights.clear();
    slots.clear();
    wide.clear();
    // The blocked copy where one was made and the kernel reads it (the AVX2 kernel).
    let blocked = match kernel {
        Kernel::Avx2(_) => super::blocked::made_blocked_planes(bundle).map(|b| b.tile(set, t)),
        Kernel::Portable => None,
    };
    let mut constant = Vec3::ZERO;
    let mut bytes = 0u64;
    // Walk the shorter list: the tile's non-zero planes filtered by the mask, or the kept cells
    // (a few hundred frames of a 6500-source nested bundle, whose unoccluded ground makes nearly
    // every plane of a tile non-zero). Both are ascending: the same sum either way.
    let nonzero = bundle.nonzero_cells(set, t);
    let walk: &mut dyn Iterator<Item = u32> = if cells.kept.len() < nonzero.len() {
        &mut cells.kept.iter().copied()
    } else {
        &mut nonzero.iter().copied().filter(|&i| cells.keep[i as usize])
    };
    let mut last_scale = 0.0f32;
    for i in walk {
        let w = r[i as usize];
        let plane = bundle.plane(set, t, i as usize);
        if let Plane::F16(v, s) = plane {
            // A plane sharing the values of the one just gathered (an RGB bundle's white light:
            // a source's three planes, one stored copy) joins its weight: one pass, not three.
            if let (Some(last), Some(lw)) = (planes.last(), weights.last_mut())
                && std::ptr::eq(*last, v)
                && last_scale == s
            {
                *lw = (Vec3::from(*lw) + w * s).to_array();
                continue;
            }
            last_scale = s;
        }
        bytes += plane.bytes() as u64;
        match plane {
            Plane::Zero => {}
            Plane::Constant(c) => constant += w * c,
            Plane::F16(v, s) => {
                planes.push(v);
                weights.push((w * s).to_array());
                if let Some(b) = &blocked {
                    slots.push(b.slot(i as usize));
                }
            }
            Plane::F32(v, s) => wide.push((v, w * s)),
        }
    }
    let c = constant.to_array();
    for o in out.iter_mut() {
        *o = if add {
            [o[0] + c[0], o[1] + c[1], o[2] + c[2]]
        } else {
            c
        };
    }
    // Blocked where at least three quarters of the tile's planes are read. The blocked walk
    // fetches every line of the tile (a skipped plane is a 48-byte gap inside the lines it
    // shares), the file's walk only the kept planes; with the blocked walk at 54–65 % of the
    // read bandwidth and the file's at 41–46 % (docs/gpu.md), the blocked one is faster when
    // more than about 0.44 / 0.6 ≈ 0.73 of the planes are kept. Fewer (a pruned light, a cut's
    // few of many): the file's planes, each read on its own.
    match blocked {
        Some(b) if 4 * planes.len() >= 3 * b.slots => {
            kernel
                .add_blocked(out, b.values, b.slots, slots, weights)
                .expect("the blocked copy exists only for the AVX2 kernel");
        }
        _ => kernel.add_f16(out, planes, weights),
    }
    for &(v, ws) in wide.iter() {
        for (o, &x) in out.iter_mut().zip(v) {
            for (c, weight) in [ws.x, ws.y, ws.z].into_iter().enumerate() {
                o[c] += weight * x;
            }
        }
    }
    bytes
}
