//! One near source: a triangle that emits uniformly from both faces.

use super::polygon::projected_solid_angle;
use crate::scene::{Cone, Scene, SurfacePoint};
use glam::{DVec3, Vec3};
use std::f64::consts::FRAC_1_PI;

/// A triangle emitting radiance `radiance` (linear RGB) from both faces: a lamp's shade, a patch
/// of a room's radiance map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Patch {
    /// The corners, scene frame (metres).
    pub corners: [DVec3; 3],
    /// Radiance, linear RGB (the transport is per unit radiance; this is what the truth renderer
    /// lights with).
    pub radiance: DVec3,
}

/// [`Patch::transport`] at one point: with the virtual object as an occluder (`T°`) and without
/// it (`Tˢ`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearTransport {
    /// `T°`: the object and the real scene occlude.
    pub with_object: f64,
    /// `Tˢ`: the real scene alone occludes.
    pub without_object: f64,
    /// Shadow rays traced.
    pub rays: u64,
}

impl Patch {
    /// A patch of radiance `radiance` over the triangle `a, b, c`.
    pub fn new(a: DVec3, b: DVec3, c: DVec3, radiance: DVec3) -> Self {
        Self {
            corners: [a, b, c],
            radiance,
        }
    }

    /// The two triangles `a b c` and `a c d` of the planar quad `a b c d` (corners in order), of
    /// radiance `radiance`.
    pub fn quad(a: DVec3, b: DVec3, c: DVec3, d: DVec3, radiance: DVec3) -> [Self; 2] {
        [Self::new(a, b, c, radiance), Self::new(a, c, d, radiance)]
    }

    /// The unit normal (by the corners' winding; the patch emits from both faces).
    pub fn normal(&self) -> DVec3 {
        let [a, b, c] = self.corners;
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// Area, m².
    pub fn area(&self) -> f64 {
        let [a, b, c] = self.corners;
        0.5 * (b - a).cross(c - a).length()
    }

    /// The centroid.
    pub fn centroid(&self) -> DVec3 {
        let [a, b, c] = self.corners;
        (a + b + c) / 3.0
    }

    /// A sphere holding the patch: its centroid and the farthest corner's distance.
    pub fn bounding_sphere(&self) -> (DVec3, f64) {
        let m = self.centroid();
        let r = self
            .corners
            .iter()
            .map(|c| c.distance(m))
            .fold(0.0, f64::max);
        (m, r)
    }

    /// The `4^levels` triangles of `levels` midpoint subdivisions, each with this radiance.
    pub fn subdivided(&self, levels: u32) -> Vec<Patch> {
        let mut out = vec![*self];
        for _ in 0..levels {
            out = out
                .iter()
                .flat_map(|t| {
                    let [a, b, c] = t.corners;
                    let (ab, bc, ca) = ((a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0);
                    [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
                        .map(|corners| Patch { corners, ..*t })
                })
                .collect();
        }
        out
    }

    /// The point of the patch at `(u₁, u₂) ∈ [0, 1)²`: `s = √u₁`, `a(1 − s) + b s(1 − u₂) + c s u₂`,
    /// which maps equal areas of the square to equal areas of the triangle (its Jacobian is the
    /// constant `2A`), so that strata of the square are strata of the patch.
    pub fn point_at(&self, u1: f64, u2: f64) -> DVec3 {
        let [a, b, c] = self.corners;
        let s = u1.sqrt();
        a * (1.0 - s) + b * (s * (1.0 - u2)) + c * (s * u2)
    }

    /// The exact unoccluded transport to a point at `p` with unit normal `n`:
    /// `(1/π) ∫ max(0, n·ω) dω` over the patch ([`projected_solid_angle`]).
    pub fn unoccluded_transport(&self, p: DVec3, n: DVec3) -> f64 {
        projected_solid_angle(p, n, &self.corners) * FRAC_1_PI
    }

    /// The cone of directions from `p` that can reach the patch.
    pub fn cone_from(&self, p: DVec3) -> Cone {
        let (m, r) = self.bounding_sphere();
        Cone::towards_sphere(p, m, r * 1.0001)
    }

    /// The bake's estimate of the patch's transport to surface point `pt` (see the [module
    /// docs](super)), with and without the virtual object: `side²` stratified samples over the
    /// patch's area, jittered by the stateless hash of `(seed, key, stratum)`, each standing for
    /// `A / side²` and traced to its point (the visibility of a point at distance `r` is a ray
    /// with `t < r`). Without `object` the object is not traced (`T° = Tˢ`). A patch that no
    /// occluder's cone reaches is unoccluded at every sample, and costs no ray.
    pub fn transport(
        &self,
        scene: &Scene,
        pt: &SurfacePoint,
        side: u32,
        (seed, key): (u64, u64),
        object: bool,
    ) -> NearTransport {
        let side = side.max(1);
        let n = pt.normal.as_dvec3();
        let origin = pt.ray_origin();
        let o = origin.as_dvec3();
        let cones = scene.occluder_cones(pt);
        let cone = self.cone_from(o);
        let meets = |k: &Cone| k.axis.angle_between(cone.axis) <= k.half_angle + cone.half_angle;
        // The ground blocks a segment only where it ends below the ground (a lamp under the floor).
        let ground = f64::from(scene.ground().0);
        let below = cones.ground_below && self.corners.iter().any(|c| c.z < ground);
        let real_may = below || cones.real.iter().any(meets);
        let object_may = object && cones.object.iter().any(meets);
        let nq = self.normal();
        let weight = self.area() / f64::from(side * side);
        let (mut with, mut without, mut rays) = (0.0, 0.0, 0u64);
        let s = f64::from(side);
        for k in 0..side * side {
            let h = crate::rng::hash4(seed, key, u64::from(k), 0x6e65_6172);
            let (j1, j2) = crate::rng::unit_pair(h);
            let q = self.point_at(
                (f64::from(k / side) + j1) / s,
                (f64::from(k % side) + j2) / s,
            );
            let to = q - o;
            let r2 = to.length_squared();
            let r = r2.sqrt();
            let w = to / r;
            let cos_p = n.dot(w);
            if cos_p <= 0.0 || r2 <= 0.0 {
                continue;
            }
            let g = cos_p * nq.dot(w).abs() / r2 * weight;
            let dir: Vec3 = w.as_vec3();
            let t_max = r as f32;
            let by_real = real_may && {
                rays += 1;
                scene.blocked_by_real_within(origin, dir, t_max)
            };
            if by_real {
                continue;
            }
            without += g;
            let by_object = object_may && {
                rays += 1;
                scene.blocked_by_object_within(origin, dir, t_max)
            };
            if !by_object {
                with += g;
            }
        }
        if !object {
            with = without;
        }
        NearTransport {
            with_object: with * FRAC_1_PI,
            without_object: without * FRAC_1_PI,
            rays,
        }
    }
}
