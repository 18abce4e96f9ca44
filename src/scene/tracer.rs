//! Ray casting against the scene: the ground plane (analytic) and two triangle sets, each in its own
//! compressed wide BVH (`obvhs`): the virtual object and the proxies of real occluders.

use super::Mesh;
use super::occluder::{PartFrom, PartOccluder, RayDir, ShadowRay};
use glam::{Vec3, Vec3A};
use obvhs::{
    BvhBuildParams,
    cwbvh::{CwBvh, builder::build_cwbvh_from_tris},
    ray::{Ray, RayHit},
    triangle::Triangle,
};
use std::time::Duration;

/// Offset along the geometric normal for rays leaving a surface, metres. Set by the f32 precision of
/// hit points a few metres from the origin (≈ 1e-6 m) with a wide margin; small against any feature
/// of a room-scale scene.
pub const RAY_EPSILON: f32 = 1e-4;

/// A bounding sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre.
    pub centre: Vec3,
    /// Radius.
    pub radius: f32,
}

impl Sphere {
    /// Smallest-ish sphere around `points` (centre of the bounding box).
    pub fn around(points: &[Vec3]) -> Self {
        let (lo, hi) = points.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let centre = 0.5 * (lo + hi);
        let radius = points
            .iter()
            .map(|p| p.distance(centre))
            .fold(0.0f32, f32::max);
        Self { centre, radius }
    }
}

/// A set of triangle meshes with a BVH, per-triangle part index and per-vertex normals.
#[derive(Clone)]
pub struct TriangleSet {
    mesh: Mesh,
    triangles: Vec<Triangle>,
    part_of_triangle: Vec<u32>,
    bvh: Option<CwBvh>,
    bounds: Vec<Sphere>,
    /// Each part's shadow-ray test ([`PartOccluder`]); `None` for a part without triangles.
    occluders: Vec<Option<PartOccluder>>,
}

impl std::fmt::Debug for TriangleSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TriangleSet")
            .field("triangles", &self.triangles.len())
            .field("parts", &self.bounds.len())
            .finish()
    }
}

/// Where a ray hit a triangle set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetHit {
    /// Ray parameter.
    pub t: f32,
    /// Which part (mesh entry in the pipeline file).
    pub part: u32,
    /// Interpolated unit normal.
    pub shading_normal: Vec3,
    /// Unit normal of the triangle's plane.
    pub geometric_normal: Vec3,
}

impl TriangleSet {
    /// Build from parts (one per mesh entry).
    pub fn new(parts: &[Mesh]) -> Self {
        let mut mesh = Mesh::default();
        let mut part_of_triangle = Vec::new();
        let mut bounds = Vec::new();
        let mut occluders = Vec::new();
        for (i, part) in parts.iter().enumerate() {
            occluders.push(PartOccluder::new(
                &part.positions,
                &part.triangles,
                part.torus,
            ));
            mesh.append(part);
            part_of_triangle.extend(std::iter::repeat_n(i as u32, part.triangles.len()));
            bounds.push(Sphere::around(&part.positions));
        }
        let triangles: Vec<Triangle> = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| Vec3A::from(mesh.positions[i as usize]));
                Triangle {
                    v0: a,
                    v1: b,
                    v2: c,
                }
            })
            .collect();
        let bvh = (!triangles.is_empty()).then(|| {
            build_cwbvh_from_tris(
                &triangles,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        });
        Self {
            mesh,
            triangles,
            part_of_triangle,
            bvh,
            bounds,
            occluders,
        }
    }

    /// Each part's shadow-ray test, in part order (`None` for a part without triangles).
    pub fn occluders(&self) -> &[Option<PartOccluder>] {
        &self.occluders
    }

    /// Bounding spheres, one per part.
    pub fn bounds(&self) -> &[Sphere] {
        &self.bounds
    }

    /// The merged mesh.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// Whether the set has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Closest hit along `origin + t·dir`, `t ∈ (0, t_max)`.
    pub fn closest(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<SetHit> {
        let bvh = self.bvh.as_ref()?;
        let ray = Ray::new(origin.into(), dir.into(), 0.0, t_max);
        let mut hit = RayHit::none();
        if !bvh.ray_traverse(ray, &mut hit, |r, id| {
            self.triangles[bvh.primitive_indices[id] as usize].intersect(r)
        }) {
            return None;
        }
        let tri = bvh.primitive_indices[hit.primitive_id as usize] as usize;
        let t = &self.triangles[tri];
        let [i0, i1, i2] = self.mesh.triangles[tri].map(|i| i as usize);
        let n = &self.mesh.normals;
        let (u, v) = barycentric(t, origin + dir * hit.t);
        let shading = (n[i0] * (1.0 - u - v) + n[i1] * u + n[i2] * v).normalize_or_zero();
        let geometric = Vec3::from(t.compute_normal());
        Some(SetHit {
            t: hit.t,
            part: self.part_of_triangle[tri],
            shading_normal: if shading == Vec3::ZERO {
                geometric
            } else {
                shading
            },
            geometric_normal: geometric,
        })
    }

    /// Whether anything lies along `origin + t·dir`, `t > 0`: each part's [`PartOccluder`], which
    /// settles most rays by geometry alone.
    pub fn occludes(&self, origin: Vec3, dir: Vec3) -> bool {
        self.occludes_parts(origin, dir, PartMask::ALL, None)
    }

    /// [`occludes`](Self::occludes) by the parts in `parts` only: the caller knows the others
    /// cannot reach `dir` (it lies outside their cones, [`crate::scene::OccluderCones`]).
    /// `leaving = (k, n)`: every vertex of part `k` lies behind the plane through `origin` with
    /// normal `n` ([`behind`](Self::behind)), so a ray with `dir·n ≥ 0` cannot reach `k`: a
    /// point's own part, seen from just off its surface, settles without a test.
    pub fn occludes_parts(
        &self,
        origin: Vec3,
        dir: Vec3,
        parts: PartMask,
        leaving: Option<(u32, Vec3)>,
    ) -> bool {
        let ray = ShadowRay::new(origin, dir);
        self.occluders.iter().enumerate().any(|(k, p)| {
            let Some(p) = p else { return false };
            parts.contains(k as u32)
                && !leaving.is_some_and(|(own, n)| own == k as u32 && dir.dot(n) >= 0.0)
                && p.occludes_ray(&ray)
        })
    }

    /// The parts' tests prepared for rays leaving `origin` ([`PartOccluder::from_origin`]): for
    /// the many rays of one surface point.
    pub fn from_origin(&self, origin: Vec3) -> SetFrom<'_> {
        SetFrom {
            parts: self
                .occluders
                .iter()
                .map(|p| p.as_ref().map(|p| p.from_origin(origin)))
                .collect(),
        }
    }

    /// Whether every vertex of part `k` lies behind the plane through `origin` with normal `n`
    /// (by a tenth of [`SHELL_MARGIN`](super::occluder::SHELL_MARGIN) at least): then no ray
    /// from `origin` with `dir·n ≥ 0` can reach it. True of a shadow ray's origin
    /// ([`RAY_EPSILON`] off the surface) on a convex part, for its own part.
    pub fn behind(&self, k: u32, origin: Vec3, n: Vec3) -> bool {
        self.occluders
            .get(k as usize)
            .and_then(Option::as_ref)
            .is_some_and(|p| p.behind(origin, n))
    }

    /// [`occludes`](Self::occludes) by the whole set's BVH alone: the reference it is tested
    /// against.
    pub fn occludes_by_triangles(&self, origin: Vec3, dir: Vec3) -> bool {
        let Some(bvh) = self.bvh.as_ref() else {
            return false;
        };
        let ray = Ray::new(origin.into(), dir.into(), 0.0, f32::INFINITY);
        !bvh.ray_traverse_miss(ray, |r, id| {
            self.triangles[bvh.primitive_indices[id] as usize].intersect(r)
        })
    }
}

/// A [`TriangleSet`]'s part tests prepared for one ray origin ([`TriangleSet::from_origin`]).
#[derive(Debug, Clone)]
pub struct SetFrom<'a> {
    parts: Vec<Option<PartFrom<'a>>>,
}

impl SetFrom<'_> {
    /// [`TriangleSet::occludes_parts`] for a ray from the prepared origin: the same answer.
    pub fn occludes_parts(&self, dir: Vec3, parts: PartMask, leaving: Option<(u32, Vec3)>) -> bool {
        let ray = RayDir::new(dir);
        self.parts.iter().enumerate().any(|(k, p)| {
            let Some(p) = p else { return false };
            parts.contains(k as u32)
                && !leaving.is_some_and(|(own, n)| own == k as u32 && dir.dot(n) >= 0.0)
                && p.occludes_ray(&ray)
        })
    }

    /// Whether any part blocks the ray ([`TriangleSet::occludes`]).
    pub fn occludes(&self, dir: Vec3) -> bool {
        self.occludes_parts(dir, PartMask::ALL, None)
    }
}

/// A set of parts, a bit each for parts 0–62; bit 63 stands for every part from 63 on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PartMask(pub u64);

impl PartMask {
    /// No part.
    pub const NONE: Self = Self(0);
    /// Every part.
    pub const ALL: Self = Self(u64::MAX);

    /// Add part `k`.
    pub fn insert(&mut self, k: u32) {
        self.0 |= 1 << k.min(63);
    }

    /// Whether part `k` is in the set.
    pub fn contains(self, k: u32) -> bool {
        self.0 & (1 << k.min(63)) != 0
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// Barycentric weights `(u, v)` of `p` on `v1` and `v2` of triangle `t` (`v0` gets `1 − u − v`).
fn barycentric(t: &Triangle, p: Vec3) -> (f32, f32) {
    let (a, b, c) = (Vec3::from(t.v0), Vec3::from(t.v1), Vec3::from(t.v2));
    let (e0, e1, e2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (e2.dot(e0), e2.dot(e1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < f32::MIN_POSITIVE {
        return (0.0, 0.0);
    }
    ((d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den)
}

/// Ray parameter where `origin + t·dir` meets the plane `z = height`, if ahead of the origin.
pub fn plane_hit(origin: Vec3, dir: Vec3, height: f32) -> Option<f32> {
    if dir.z == 0.0 {
        return None;
    }
    let t = (height - origin.z) / dir.z;
    (t > 0.0 && t.is_finite()).then_some(t)
}
