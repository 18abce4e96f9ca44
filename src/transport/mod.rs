//! Light transport from every cell to one surface point, for both reference frames at once: what
//! the bake integrates for its frames, and what the runtime computes again where it needs the
//! bake's transport at a point (the light from shadows' observed pixels, `crate::inverse::observe`;
//! a disk's bounced light, `crate::sun`). It sits below all three.
//!
//! For a Lambertian point `p` with normal `n` and albedo `ρ`, the frames are `O_i(p) = ρ·T°_i(p)` and
//! `S_i(p) = ρ·Tˢ_i(p)` with the scalar transport
//!
//! ```text
//! T_i(p) = (1/π) ∫_cell_i V(p, ω) max(0, n·ω) dω
//! ```
//!
//! (`V` with the object for `T°`, without it for `Tˢ`). It is estimated as `(1/π)·E_i(n)·v_i`:
//! `E_i(n) = ∫_cell max(0, n·ω) dω` exactly ([`CellBounds::clipped_cosine_integral`](crate::dome::CellBounds::clipped_cosine_integral)) times the
//! cosine-weighted visible fraction `v_i = Σ_j V(ω_j) c_j / Σ_j c_j` over `k×k` jittered strata of the
//! cell's equal-area parametrization, `c_j = max(0, n·ω_j)`. Where no occluder can reach the cell
//! (outside every [`Cone`](crate::scene::Cone)), `v_i = 1` and nothing is traced: unoccluded light is
//! exact, and one pass over a pixel fills all `n` cells.

pub mod bounce;

use crate::dome::{CellSampler, Dome};
use crate::rng::{hash4, unit_pair};
use crate::scene::{OccluderCones, PartMask, RaysFrom, Scene, SurfaceKind, SurfacePoint};
use glam::{DVec3, Vec3};
use std::f64::consts::FRAC_1_PI;

/// Transport of one point for every cell.
#[derive(Debug, Clone, PartialEq)]
pub struct PointTransport {
    /// `T°_i`, with the object.
    pub with_object: Vec<f32>,
    /// `Tˢ_i`, without it.
    pub without_object: Vec<f32>,
    /// Whether some shadow ray was blocked by the object but not by the real scene, i.e.
    /// `T°_i ≠ Tˢ_i` for some cell.
    pub influenced: bool,
    /// Shadow rays traced.
    pub rays: u64,
}

/// Cells whose directions an occluder may reach, as masks over the dome: whether any occluder
/// may (the cell is traced), and which object parts may ([`PartMask`]; a shadow ray of the cell is
/// tested against those alone).
pub fn cells_to_trace(dome: &Dome, cones: &OccluderCones) -> (Vec<bool>, Vec<PartMask>) {
    let n = dome.len();
    let (mut any, mut object) = (vec![false; n], vec![PartMask::NONE; n]);
    let p = dome.partition();
    let cells = dome.cells();
    for ((c, &part), range) in cones
        .object
        .iter()
        .zip(&cones.object_parts)
        .zip(&cones.object_boxes)
    {
        p.for_each_cell_in_cone(c.axis, c.half_angle, |i| {
            if range.overlaps(&cells[i as usize].bounds) {
                any[i as usize] = true;
                object[i as usize].insert(part);
            }
        });
    }
    for c in &cones.real {
        p.for_each_cell_in_cone(c.axis, c.half_angle, |i| any[i as usize] = true);
    }
    if cones.ground_below {
        for (i, cell) in dome.cells().iter().enumerate() {
            if cell.bounds.z_bottom < 0.0 {
                any[i] = true;
            }
        }
    }
    (any, object)
}

/// Unoccluded `E_i(n)` for every cell.
pub fn cosine_integrals(dome: &Dome, n: DVec3) -> Vec<f64> {
    dome.cells().iter().map(|c| c.cosine_integral(n)).collect()
}

/// Estimate the transport of `point` for every cell of `dome`.
///
/// `ground_integrals` are the `E_i` of the ground's normal (+z), computed once per bake;
/// `(strata, penumbra)` are `k` (`k²` samples per traced cell) and, where those samples are
/// neither all visible nor all blocked, the finer `p` whose `p²` samples replace them; `seed` and
/// `pixel` select the jitter deterministically. With `only`, cells not marked are skipped (their
/// transport is 0).
#[allow(clippy::too_many_arguments)]
pub fn point_transport(
    scene: &Scene,
    dome: &Dome,
    ground_integrals: &[f64],
    point: &SurfacePoint,
    (strata, penumbra): (u32, Option<u32>),
    seed: u64,
    pixel: u64,
    only: Option<&[bool]>,
) -> PointTransport {
    let n = point.normal.as_dvec3();
    let local;
    let integrals = if point.kind == SurfaceKind::Ground {
        ground_integrals
    } else {
        local = cosine_integrals(dome, n);
        &local
    };
    let cones = scene.occluder_cones(point);
    let (trace, mut object_cells) = cells_to_trace(dome, &cones);
    let origin = point.ray_origin();
    // Every ray of the point leaves `origin`: the tests are prepared for it once.
    let rays = scene.rays_from(origin);
    // A point's own part: tested wherever another part may block (as the whole object was), but
    // rays that leave it (most of them) settle at once.
    let mut leaving = None;
    if let SurfaceKind::Object(k) = point.kind {
        for m in object_cells.iter_mut().filter(|m| !m.is_empty()) {
            m.insert(k);
        }
        let n_g = point.geometric_normal;
        leaving = scene.object().behind(k, origin, n_g).then_some((k, n_g));
    }
    let object = |i: usize| (object_cells[i], leaving);
    let mut out = PointTransport {
        with_object: vec![0.0; dome.len()],
        without_object: vec![0.0; dome.len()],
        influenced: false,
        rays: 0,
    };
    // First pass: a traced cell on its k × k grid.
    let first_pass = |i: usize| -> Option<Visibility> {
        (trace[i] && integrals[i] > 0.0 && only.is_none_or(|m| m[i])).then(|| {
            visible_fraction(
                &rays,
                &dome.cells()[i].sampler,
                n,
                strata,
                [seed, pixel, i as u64],
                object(i),
            )
        })
    };
    // With a penumbra pass every cell's first pass is needed before any is final (a cell looks
    // at its neighbours'); without, each is final as it is made (no per-point table).
    let first: Vec<Option<Visibility>> = match penumbra {
        Some(_) => (0..dome.len()).map(first_pass).collect(),
        None => Vec::new(),
    };
    // Where a shadow edge may cross a cell — its own samples disagree, or a neighbour's differ
    // from its (an edge 2 × 2 samples missed runs on into the next cell) — the finer grid
    // instead (a fresh jitter).
    let state = |v: &Visibility| -> u8 {
        let one = |f: f64| {
            if f <= 0.0 {
                0
            } else if f >= 1.0 {
                2
            } else {
                1
            }
        };
        3 * one(v.with_object) + one(v.without_object)
    };
    let partial = |v: &Visibility| {
        let p = |f: f64| f > 0.0 && f < 1.0;
        p(v.with_object) || p(v.without_object)
    };
    let edge = |i: usize| -> bool {
        let Some(v) = &first[i] else { return false };
        partial(v)
            || dome.cells()[i].neighbours.iter().any(|&j| {
                first[j as usize]
                    .as_ref()
                    .is_some_and(|u| state(u) != state(v))
            })
    };
    let edges: Vec<bool> = match penumbra {
        Some(_) => (0..first.len()).map(edge).collect(),
        None => Vec::new(),
    };
    for (i, cell) in dome.cells().iter().enumerate() {
        let e = integrals[i];
        if e <= 0.0 || only.is_some_and(|m| !m[i]) {
            continue;
        }
        let v = match penumbra {
            Some(_) => first[i],
            None => first_pass(i),
        };
        let (vis_o, vis_s) = match &v {
            Some(v) => {
                let v = match penumbra.filter(|_| edges[i]) {
                    Some(p) => {
                        let fine = visible_fraction(
                            &rays,
                            &cell.sampler,
                            n,
                            p,
                            [seed ^ PENUMBRA_SEED, pixel, i as u64],
                            object(i),
                        );
                        Visibility {
                            rays: v.rays + fine.rays,
                            object_blocked: v.object_blocked || fine.object_blocked,
                            ..fine
                        }
                    }
                    None => *v,
                };
                out.rays += v.rays;
                out.influenced |= v.object_blocked;
                (v.with_object, v.without_object)
            }
            None => (1.0, 1.0),
        };
        out.with_object[i] = (FRAC_1_PI * e * vis_o) as f32;
        out.without_object[i] = (FRAC_1_PI * e * vis_s) as f32;
    }
    out
}

/// The version of the transport's sampling code: raised whenever a change can alter the baked
/// bytes of an unchanged pipeline (the scene hash, which keys the bundle cache, mixes it in, so a
/// cached bundle of older code is baked again). 2: each stratum's direction from
/// [`CellSampler`] (the azimuth's sine and cosine by the angle sum, a few ulps from `sin_cos`).
/// 3: bounce paths also drawn towards the real occluders' cones ([`bounce`]).
/// 4: the bounces' stopping rule also holds a real surface's `Tˢ` (not only `D`) to its tolerance.
pub const SAMPLING_VERSION: u32 = 4;

/// Mixed into the seed of a cell's penumbra pass, so that its jitter is not the first pass's.
const PENUMBRA_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

#[derive(Clone, Copy)]
struct Visibility {
    with_object: f64,
    without_object: f64,
    object_blocked: bool,
    rays: u64,
}

fn visible_fraction(
    rays: &RaysFrom<'_>,
    cell: &CellSampler,
    n: DVec3,
    strata: u32,
    key: [u64; 3],
    (parts, leaving): (PartMask, Option<(u32, Vec3)>),
) -> Visibility {
    let k = f64::from(strata.max(1));
    let (mut sum_c, mut sum_o, mut sum_s) = (0.0, 0.0, 0.0);
    let mut v = Visibility {
        with_object: 1.0,
        without_object: 1.0,
        object_blocked: false,
        rays: 0,
    };
    for j in 0..strata.max(1) * strata.max(1) {
        let (a, b) = (f64::from(j / strata.max(1)), f64::from(j % strata.max(1)));
        let (ju, jv) = unit_pair(hash4(key[0], key[1], key[2], u64::from(j)));
        let d = cell.direction((a + ju) / k, (b + jv) / k);
        let c = n.dot(d);
        if c <= 0.0 {
            continue;
        }
        let df = d.as_vec3();
        v.rays += 1;
        sum_c += c;
        if rays.blocked_by_real(df) {
            continue;
        }
        sum_s += c;
        if !parts.is_empty() && rays.object.occludes_parts(df, parts, leaving) {
            v.object_blocked = true;
            continue;
        }
        sum_o += c;
    }
    if sum_c > 0.0 {
        v.with_object = sum_o / sum_c;
        v.without_object = sum_s / sum_c;
    }
    v
}

/// The bake's sampling of the transport, as a bundle records it (its `[bake]` section in the
/// metadata): what the runtime needs to compute the same transport the bake did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
pub struct TransportSampling {
    /// Strata per side of each traced cell.
    pub strata: u32,
    /// Strata per side where the penumbra is (a second pass), if the bake made one.
    #[serde(default)]
    pub penumbra_strata: Option<u32>,
    /// The jitter's seed.
    #[serde(default)]
    pub seed: u64,
}

impl TransportSampling {
    /// The sampling a bundle's recorded bake settings name; `None` when they do not (a bundle
    /// from another baker).
    pub fn from_record(bake: &serde_json::Value) -> Option<Self> {
        <Self as serde::Deserialize>::deserialize(bake).ok()
    }
}
