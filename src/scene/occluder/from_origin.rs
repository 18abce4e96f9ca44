//! A part's shadow-ray test prepared for one ray origin.
//!
//! Every shadow ray of a surface point leaves the same origin `o` (a pixel's `k²` strata in each of
//! its traced cells: hundreds of rays), so what depends on `o` alone is computed once: each face
//! plane's distance `h − n·o`, the sphere's or torus's centre relative to `o`, the bounding box
//! relative to `o`. A ray then costs only what depends on its direction: its inverse once for all
//! parts ([`RayDir`]), the box test, and one dot product per face plane where the reference,
//! [`PartOccluder::occludes_ray`], takes two (both share the solids' tests themselves). The box
//! test stays first: it is cheaper than any solid and turns away the rays that pass the part by
//! (a version that skipped it for boxes and spheres was slower).
//!
//! The answers are the reference's: where the solids settle a ray they are right by the margin
//! argument of the parent module whatever rounding the two orders of operations differ by (≈ 10⁻¹⁶
//! of a ray parameter against a margin of 2.5·10⁻⁵ m), and where they do not the part's triangles
//! decide, as there. `tests/occluder.rs` checks the two against the triangles ray by ray.

use super::{
    PartOccluder, Shell, Verdict, meets_box_relative, planes_verdict, sphere_verdict, torus_verdict,
};
use glam::{DVec3, Vec3};

/// Face planes held inline per origin; a part with more takes the reference's solids per ray.
const INLINE_PLANES: usize = 8;

/// [`PartOccluder`] prepared for rays from one origin ([`PartOccluder::from_origin`]).
#[derive(Debug, Clone)]
pub struct PartFrom<'a> {
    part: &'a PartOccluder,
    origin: Vec3,
    o: DVec3,
    /// The bounding box relative to the origin, `lo − o` and `hi − o`.
    lo: DVec3,
    hi: DVec3,
    shell: ShellFrom,
}

#[derive(Debug, Clone, Copy)]
enum ShellFrom {
    /// No solids, or more face planes than are held inline: the box, then the reference's solids.
    Reference,
    /// `h − n·o` of each face plane, in the part's plane order.
    Planes { dist: [f64; INLINE_PLANES] },
    /// The sphere's centre relative to the origin.
    Spheres { oc: DVec3, inner: f64, outer: f64 },
    /// The origin relative to the torus's centre.
    Torus { q: DVec3 },
}

impl PartOccluder {
    /// This part's test for rays leaving `origin`.
    pub fn from_origin(&self, origin: Vec3) -> PartFrom<'_> {
        let o = origin.as_dvec3();
        let shell = match &self.shell {
            Shell::Planes(planes) if planes.len() <= INLINE_PLANES => {
                let mut dist = [0.0; INLINE_PLANES];
                for (d, &(n, h)) in dist.iter_mut().zip(planes) {
                    *d = h - n.dot(o);
                }
                ShellFrom::Planes { dist }
            }
            &Shell::Spheres {
                centre,
                inner,
                outer,
            } => ShellFrom::Spheres {
                oc: centre - o,
                inner,
                outer,
            },
            &Shell::Torus { centre, .. } => ShellFrom::Torus { q: o - centre },
            _ => ShellFrom::Reference,
        };
        PartFrom {
            part: self,
            origin,
            o,
            lo: self.lo - o,
            hi: self.hi - o,
            shell,
        }
    }
}

/// A shadow ray's direction as the prepared tests take it: in f64, with its inverse (for the
/// box tests), made once for every part the ray is tested on.
#[derive(Debug, Clone, Copy)]
pub struct RayDir {
    dir: Vec3,
    d: DVec3,
    /// `1/d` per axis (infinite on an axis the ray runs along).
    inv: DVec3,
}

impl RayDir {
    /// The direction `dir` (not necessarily of unit length).
    pub fn new(dir: Vec3) -> Self {
        let d = dir.as_dvec3();
        Self {
            dir,
            d,
            inv: DVec3::ONE / d,
        }
    }
}

impl PartFrom<'_> {
    /// Whether `origin + t·dir`, `t > 0`, crosses one of the part's triangles: the answer of
    /// [`PartOccluder::occludes`] for this origin.
    pub fn occludes(&self, dir: Vec3) -> bool {
        self.occludes_ray(&RayDir::new(dir))
    }

    /// [`occludes`](Self::occludes) of a ray prepared once for all the parts it meets.
    pub fn occludes_ray(&self, ray: &RayDir) -> bool {
        let (dir, d) = (ray.dir, ray.d);
        if !self.meets_box(d, ray.inv) {
            return false;
        }
        let verdict = match self.shell {
            ShellFrom::Planes { dist } => {
                let Shell::Planes(planes) = &self.part.shell else {
                    unreachable!("prepared from the part's planes")
                };
                planes_verdict(planes.iter().zip(&dist).map(|(&(n, _), &h)| (n, h)), d)
            }
            ShellFrom::Spheres { oc, inner, outer } => sphere_verdict(oc, d, inner, outer),
            ShellFrom::Torus { q } => {
                let Shell::Torus {
                    axis,
                    major,
                    inner,
                    outer,
                    ..
                } = self.part.shell
                else {
                    unreachable!("prepared from the part's torus")
                };
                torus_verdict(q, d, axis, major, inner, outer)
            }
            ShellFrom::Reference => self.part.shell_verdict(self.o, d),
        };
        match verdict {
            Verdict::Blocked => true,
            Verdict::Clear => false,
            Verdict::Unknown => self.part.occludes_by_triangles(self.origin, dir),
        }
    }

    /// The bounding box's slab test, relative to the origin.
    fn meets_box(&self, d: DVec3, inv: DVec3) -> bool {
        meets_box_relative(self.lo, self.hi, d, inv)
    }
}
