//! Shadow rays against one part, settled by geometry where it can be: most rays never reach a BVH.
//!
//! The bake asks one question a billion times: does the ray `o + t·d`, `t > 0`, cross any
//! triangle of a part? For a part whose triangles bound a convex solid `P` (a box, a cylinder,
//! a tessellated sphere: checked from the mesh, not assumed from its name), two solids sandwich
//! the surface:
//!
//! - an **inner** solid `P⁻ ⊂ P`, at least [`SHELL_MARGIN`] inside every face: a ray that meets it
//!   meets `∂P` (it enters `P`, or it starts inside `P` and leaves it), so it is blocked;
//! - an **outer** solid `P⁺ ⊃ P`, at least `SHELL_MARGIN` outside every triangle: a ray that misses
//!   it misses every triangle.
//!
//! Only rays that meet `P⁺` but not `P⁻` — those that graze the surface within the margin — go to
//! the part's BVH. The solids are the face planes shifted by `∓SHELL_MARGIN` (Cyrus–Beck
//! clipping; a part with at most [`MAX_PLANES`] distinct planes: boxes, cylinders) or, for a
//! finely tessellated convex part, the largest sphere about the box centre inside every face plane
//! and the smallest one holding every vertex. A tessellated torus (the mesh says so,
//! [`TorusFrame`], and its vertices confirm it) has an inner and an outer tube about its core
//! circle instead ([`torus_verdict`]). Any other part (an arbitrary OBJ) is tested against its
//! bounding box grown by the margin, then its BVH. Every part is first tested against that box.
//!
//! The margin, 2.5·10⁻⁵ m, is over a hundred times the f32 rounding of a hit point metres from the
//! origin (≈ 10⁻⁷ m) and of the triangle test's barycentric rounding there, so no ray the triangles
//! decide one way is decided the other way by the solids. `tests/occluder.rs` checks every
//! answer against the part's triangles alone, grazing rays included.

mod from_origin;

pub use from_origin::{PartFrom, RayDir};

use super::TorusFrame;
use glam::{DVec3, Vec3, Vec3A};
use obvhs::{
    BvhBuildParams,
    cwbvh::{CwBvh, builder::build_cwbvh_from_tris},
    ray::Ray,
    triangle::Triangle,
};
use std::time::Duration;

/// How far the inner and outer solids stand off the surface, metres: a quarter of
/// [`RAY_EPSILON`](super::RAY_EPSILON), so that a shadow ray's origin (that far off its surface)
/// lies clearly outside its own part's outer solid.
pub const SHELL_MARGIN: f64 = 2.5e-5;

/// Most distinct face planes a convex part is clipped against; above it, spheres.
pub const MAX_PLANES: usize = 64;

/// Largest `triangles × vertices` for which a part's convexity is checked (a 100 000-triangle
/// scan would cost more than it saves); larger parts take the bounding-box path.
const MAX_CONVEXITY_WORK: usize = 20_000_000;

/// The solids that sandwich a convex part's surface.
#[derive(Debug, Clone)]
enum Shell {
    /// Not convex and closed: no shortcut beyond the box.
    None,
    /// Face planes `n·x ≤ h` (outward unit `n`).
    Planes(Vec<(DVec3, f64)>),
    /// Spheres about `centre`: inside every face plane, and around every vertex.
    Spheres {
        centre: DVec3,
        inner: f64,
        outer: f64,
    },
    /// Tori about the core circle of a tessellated torus ([`TorusFrame`]): tubes of radius
    /// `inner` inside the triangles and `outer` around them.
    Torus {
        centre: DVec3,
        axis: DVec3,
        major: f64,
        inner: f64,
        outer: f64,
    },
}

/// What a solid says of a ray.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Blocked,
    Clear,
    Unknown,
}

/// One part's shadow-ray test.
#[derive(Clone)]
pub struct PartOccluder {
    lo: DVec3,
    hi: DVec3,
    shell: Shell,
    triangles: Vec<Triangle>,
    bvh: CwBvh,
}

impl std::fmt::Debug for PartOccluder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PartOccluder")
            .field("triangles", &self.triangles.len())
            .field("shell", &self.shell)
            .finish()
    }
}

impl PartOccluder {
    /// The test for one part's triangles (`positions[tri[k]]`), with the torus they tessellate
    /// if known; `None` for a part without any.
    pub fn new(
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        torus: Option<TorusFrame>,
    ) -> Option<Self> {
        if triangles.is_empty() {
            return None;
        }
        let corners: Vec<[DVec3; 3]> = triangles
            .iter()
            .map(|t| t.map(|i| positions[i as usize].as_dvec3()))
            .collect();
        let (lo, hi) = corners.iter().flatten().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let tris: Vec<Triangle> = corners
            .iter()
            .map(|c| {
                let [v0, v1, v2] = c.map(|p| Vec3A::from(p.as_vec3()));
                Triangle { v0, v1, v2 }
            })
            .collect();
        // The slowest, best build: a part has thousands of triangles at most, and its BVH is
        // traversed millions of times.
        let bvh = build_cwbvh_from_tris(
            &tris,
            BvhBuildParams::very_slow_build(),
            &mut Duration::default(),
        );
        Some(Self {
            lo: lo - SHELL_MARGIN,
            hi: hi + SHELL_MARGIN,
            shell: torus
                .and_then(|t| torus_shell(&corners, t))
                .unwrap_or_else(|| shell_of(&corners, lo, hi)),
            triangles: tris,
            bvh,
        })
    }

    /// Whether the solids settle rays without the BVH (`"planes"`, `"spheres"` or `"box"`).
    pub fn shortcut(&self) -> &'static str {
        match self.shell {
            Shell::None => "box",
            Shell::Planes(_) => "planes",
            Shell::Spheres { .. } => "spheres",
            Shell::Torus { .. } => "torus",
        }
    }

    /// Whether `origin + t·dir`, `t > 0`, crosses one of the part's triangles.
    pub fn occludes(&self, origin: Vec3, dir: Vec3) -> bool {
        self.occludes_ray(&ShadowRay::new(origin, dir))
    }

    /// [`occludes`](Self::occludes) for a ray prepared once for every part it is tested on.
    pub fn occludes_ray(&self, ray: &ShadowRay) -> bool {
        if !ray.meets_box(self.lo, self.hi) {
            return false;
        }
        match self.shell_verdict(ray.o, ray.d) {
            Verdict::Blocked => true,
            Verdict::Clear => false,
            Verdict::Unknown => self.occludes_by_triangles(ray.origin, ray.dir),
        }
    }

    /// The part's bounding box, grown by [`SHELL_MARGIN`]: `(lo, hi)`.
    pub fn bounding_box(&self) -> (DVec3, DVec3) {
        (self.lo, self.hi)
    }

    /// Whether every vertex lies behind the plane through `origin` with normal `n`, by a tenth
    /// of the margin at least.
    pub fn behind(&self, origin: Vec3, n: Vec3) -> bool {
        let (o, n) = (origin.as_dvec3(), n.as_dvec3());
        let front = n.dot(o);
        self.triangles.iter().all(|t| {
            [t.v0, t.v1, t.v2]
                .iter()
                .all(|v| n.dot(Vec3::from(*v).as_dvec3()) < front - 0.1 * SHELL_MARGIN)
        })
    }

    /// What the bounding box and the solids alone say of the ray: `Some(blocked)`, or `None`
    /// where only the triangles can tell.
    pub fn settled(&self, origin: Vec3, dir: Vec3) -> Option<bool> {
        let ray = ShadowRay::new(origin, dir);
        if !ray.meets_box(self.lo, self.hi) {
            return Some(false);
        }
        match self.shell_verdict(ray.o, ray.d) {
            Verdict::Blocked => Some(true),
            Verdict::Clear => Some(false),
            Verdict::Unknown => None,
        }
    }

    /// The reference the solids stand in for: the part's triangles through its BVH.
    pub fn occludes_by_triangles(&self, origin: Vec3, dir: Vec3) -> bool {
        let ray = Ray::new(origin.into(), dir.into(), 0.0, f32::INFINITY);
        !self.bvh.ray_traverse_miss(ray, |r, id| {
            self.triangles[self.bvh.primitive_indices[id] as usize].intersect(r)
        })
    }

    fn shell_verdict(&self, o: DVec3, d: DVec3) -> Verdict {
        match &self.shell {
            Shell::None => Verdict::Unknown,
            Shell::Planes(planes) => {
                planes_verdict(planes.iter().map(|&(n, h)| (n, h - n.dot(o))), d)
            }
            &Shell::Spheres {
                centre,
                inner,
                outer,
            } => sphere_verdict(centre - o, d, inner, outer),
            &Shell::Torus {
                centre,
                axis,
                major,
                inner,
                outer,
            } => torus_verdict(o - centre, d, axis, major, inner, outer),
        }
    }
}

/// Distance of `q` (relative to the centre) from the core circle of radius `major` about `axis`.
fn core_distance(q: DVec3, axis: DVec3, major: f64) -> f64 {
    let h = q.dot(axis);
    let s = (q - axis * h).length();
    ((s - major) * (s - major) + h * h).sqrt()
}

/// Inner and outer tubes of a tessellated torus: the triangles' farthest departures from the
/// torus, sampled on a 6 × 6 barycentric grid per triangle (a flat facet departs from the curved
/// surface as a smooth bump, largest near its middle), doubled, plus the margin. `None` if a
/// vertex is off the torus (not the mesh [`TorusFrame`] says it is) or the inner tube vanishes.
fn torus_shell(corners: &[[DVec3; 3]], t: TorusFrame) -> Option<Shell> {
    let (centre, axis) = (t.centre.as_dvec3(), t.axis.as_dvec3().normalize());
    let (major, minor) = (f64::from(t.major), f64::from(t.minor));
    if !(major > minor && minor > 0.0) {
        return None;
    }
    let on_torus = corners
        .iter()
        .flatten()
        .all(|v| (core_distance(*v - centre, axis, major) - minor).abs() <= 1e-5 * major);
    if !on_torus {
        return None;
    }
    let (mut below, mut above) = (0.0f64, 0.0f64);
    const N: u32 = 6;
    for [a, b, c] in corners {
        for i in 0..=N {
            for j in 0..=N - i {
                let (u, v) = (f64::from(i) / f64::from(N), f64::from(j) / f64::from(N));
                let p = *a + (*b - *a) * u + (*c - *a) * v;
                let dev = core_distance(p - centre, axis, major) - minor;
                below = below.max(-dev);
                above = above.max(dev);
            }
        }
    }
    let inner = minor - 2.0 * below - SHELL_MARGIN;
    (inner > 0.0).then_some(Shell::Torus {
        centre,
        axis,
        major,
        inner,
        outer: minor + 2.0 * above + SHELL_MARGIN,
    })
}

/// A ray `q + t·d` (relative to the torus centre) against the tubes of radius `inner` and
/// `outer` about the core circle.
///
/// Blocked when some point of the ray lies inside the inner tube: tried at the points where the
/// ray crosses the core circle's plane and its cylinder (radius `major`) and comes nearest the
/// axis, then two Newton steps on the squared distance from the nearest of them — any point
/// found inside proves it, whether or not it is the nearest. Clear when the ray misses the solid of revolution that holds the outer tube
/// (`|h| ≤ outer`, `major − outer ≤ s ≤ major + outer` for height `h` and axial distance `s`):
/// over the range of `t` where it is within the slab, `s²` is a convex quadratic in `t`, above
/// `(major + outer)²` or below `(major − outer)²` throughout.
fn torus_verdict(q: DVec3, d: DVec3, axis: DVec3, major: f64, inner: f64, outer: f64) -> Verdict {
    let (h0, hd) = (q.dot(axis), d.dot(axis));
    let (qp, dp) = (q - axis * h0, d - axis * hd);
    // s²(t) = a t² + b t + c.
    let (a, b, c) = (dp.length_squared(), 2.0 * qp.dot(dp), qp.length_squared());
    let s2 = |t: f64| (a * t + b) * t + c;
    // The slab |h0 + t·hd| ≤ outer, t ≥ 0.
    let (t0, t1) = if hd == 0.0 {
        if h0.abs() > outer {
            return Verdict::Clear;
        }
        (0.0, f64::INFINITY)
    } else {
        let (x, y) = ((-outer - h0) / hd, (outer - h0) / hd);
        (x.min(y).max(0.0), x.max(y))
    };
    if t0 > t1 {
        return Verdict::Clear;
    }
    let (lo2, hi2) = ((major - outer).max(0.0).powi(2), (major + outer).powi(2));
    let t_min_s = if a > 0.0 {
        (-b / (2.0 * a)).clamp(t0, t1)
    } else {
        t0
    };
    let max_at_ends = s2(t0).max(if t1.is_finite() {
        s2(t1)
    } else {
        f64::INFINITY
    });
    if s2(t_min_s) > hi2 * (1.0 + 1e-12) || max_at_ends < lo2 * (1.0 - 1e-12) {
        return Verdict::Clear;
    }
    // Blocked: candidates, then Newton on g(t) = |ray(t) − nearest core point|².
    let mut candidates = [t_min_s, 0.0, 0.0, 0.0];
    let mut n = 1;
    if hd != 0.0 {
        candidates[n] = (-h0 / hd).max(0.0);
        n += 1;
    }
    if a > 0.0 {
        let disc = b * b - 4.0 * a * (c - major * major);
        if disc >= 0.0 {
            let r = disc.sqrt();
            for t in [(-b - r) / (2.0 * a), (-b + r) / (2.0 * a)] {
                candidates[n] = t.max(0.0);
                n += 1;
            }
        }
    }
    let inner2 = inner * inner;
    // g(t) = (s − major)² + h², with g' and g'' from s = √(s²(t)).
    let g = |t: f64| {
        let s = s2(t).max(0.0).sqrt();
        let h = h0 + t * hd;
        (s - major) * (s - major) + h * h
    };
    let (mut best, mut best_g) = (0.0, f64::INFINITY);
    for &t in &candidates[..n] {
        let v = g(t);
        if v < inner2 {
            return Verdict::Blocked;
        }
        if v < best_g {
            (best, best_g) = (t, v);
        }
    }
    // Newton from the nearest candidate, two steps.
    let mut t = best;
    for _ in 0..2 {
        let u = s2(t);
        if u <= 0.0 {
            break;
        }
        let (s, du) = (u.sqrt(), 2.0 * a * t + b);
        let ds = du / (2.0 * s);
        let dds = (4.0 * a * u - du * du) / (4.0 * u * s);
        let h = h0 + t * hd;
        let g1 = 2.0 * (s - major) * ds + 2.0 * h * hd;
        let g2 = 2.0 * ds * ds + 2.0 * (s - major) * dds + 2.0 * hd * hd;
        if g2 <= 0.0 {
            break;
        }
        t = (t - g1 / g2).max(0.0);
        if g(t) < inner2 {
            return Verdict::Blocked;
        }
    }
    Verdict::Unknown
}

/// The sandwiching solids of a part, if its triangles bound a convex solid.
fn shell_of(corners: &[[DVec3; 3]], lo: DVec3, hi: DVec3) -> Shell {
    let vertices: Vec<DVec3> = corners.iter().flatten().copied().collect();
    if corners.len().saturating_mul(vertices.len()) > MAX_CONVEXITY_WORK {
        return Shell::None;
    }
    let scale = (hi - lo).max_element().max(f64::MIN_POSITIVE);
    // Face planes, outward by the winding; degenerate triangles have none.
    let mut planes: Vec<(DVec3, f64)> = Vec::new();
    for [a, b, c] in corners {
        let n = (*b - *a).cross(*c - *a);
        if n.length() <= 1e-12 * scale * scale {
            continue;
        }
        let n = n.normalize();
        planes.push((n, n.dot(*a)));
    }
    // A face's vertices are coplanar to their f32 rounding (≈ 10⁻⁷ of the part's size once
    // rotated); a tenth of the margin at most, so the solids still clear the surface.
    let flat = (1e-6 * scale).min(0.1 * SHELL_MARGIN);
    // Convex: every vertex on the inner side of every face's plane.
    let convex = !planes.is_empty()
        && planes
            .iter()
            .all(|&(n, h)| vertices.iter().all(|v| n.dot(*v) <= h + flat));
    let centre = 0.5 * (lo + hi);
    // Closed: the triangles cover every direction from an inner point once (4π), which an open
    // mesh (a box without its lid) does not.
    let closed = convex && {
        let total: f64 = corners
            .iter()
            .map(|t| signed_solid_angle(t.map(|p| p - centre)))
            .sum();
        (total - 4.0 * std::f64::consts::PI).abs() <= 1e-6
    };
    if !closed {
        return Shell::None;
    }
    let mut distinct: Vec<(DVec3, f64)> = Vec::new();
    for &(n, h) in &planes {
        if !distinct
            .iter()
            .any(|&(m, g)| m.dot(n) >= 1.0 - 1e-9 && (g - h).abs() <= flat)
        {
            distinct.push((n, h));
        }
    }
    if distinct.len() <= MAX_PLANES {
        return Shell::Planes(distinct);
    }
    let inner = distinct
        .iter()
        .map(|&(n, h)| h - n.dot(centre))
        .fold(f64::INFINITY, f64::min)
        - SHELL_MARGIN;
    let outer = vertices
        .iter()
        .map(|v| v.distance(centre))
        .fold(0.0, f64::max)
        + SHELL_MARGIN;
    Shell::Spheres {
        centre,
        // A centre outside some face plane has no inner sphere.
        inner: if inner > 0.0 {
            inner
        } else {
            f64::NEG_INFINITY
        },
        outer,
    }
}

/// Solid angle of triangle `[a, b, c]` seen from the origin, signed by its winding (Van Oosterom
/// and Strackee).
fn signed_solid_angle([a, b, c]: [DVec3; 3]) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

/// A shadow ray as the parts test it: as given (f32, for the triangles) and in f64 with its
/// inverse direction (for the boxes and solids), made once per ray.
#[derive(Debug, Clone, Copy)]
pub struct ShadowRay {
    origin: Vec3,
    dir: Vec3,
    o: DVec3,
    d: DVec3,
    /// `1/d` per axis (infinite on an axis the ray runs along).
    inv: DVec3,
}

impl ShadowRay {
    /// The ray `origin + t·dir`, `t > 0`.
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        let d = dir.as_dvec3();
        Self {
            origin,
            dir,
            o: origin.as_dvec3(),
            d,
            inv: DVec3::ONE / d,
        }
    }

    /// Whether the ray meets the box `[lo, hi]` (slabs; an axis the ray runs along must hold
    /// the origin).
    fn meets_box(&self, lo: DVec3, hi: DVec3) -> bool {
        meets_box_relative(lo - self.o, hi - self.o, self.d, self.inv)
    }
}

/// Cyrus–Beck on `t ∈ (0, ∞)` against the inner and outer polytopes at once, from each face
/// plane's outward normal `n` and distance from the origin `h − n·o`: one division per plane, and
/// out as soon as the outer polytope is missed (the inner one, inside it, is then missed too).
fn planes_verdict(planes: impl Iterator<Item = (DVec3, f64)>, d: DVec3) -> Verdict {
    let (mut enter, mut exit) = ([0.0f64; 2], [f64::INFINITY; 2]);
    for (n, dist) in planes {
        let den = n.dot(d);
        let (inner, outer) = (dist - SHELL_MARGIN, dist + SHELL_MARGIN);
        // A ray moving less than 10⁻³⁰⁸ of its length along `n` is parallel to the plane for
        // every `t` a scene holds (and `1/den` would overflow).
        if den.abs() < f64::MIN_POSITIVE {
            if inner < 0.0 {
                exit[0] = f64::NEG_INFINITY;
            }
            if outer < 0.0 {
                return Verdict::Clear;
            }
            continue;
        }
        let inv = 1.0 / den;
        let (t_in, t_out) = (inner * inv, outer * inv);
        if den < 0.0 {
            enter[0] = enter[0].max(t_in);
            enter[1] = enter[1].max(t_out);
        } else {
            exit[0] = exit[0].min(t_in);
            exit[1] = exit[1].min(t_out);
        }
        if enter[1] > exit[1] {
            return Verdict::Clear;
        }
    }
    if enter[0] <= exit[0] {
        Verdict::Blocked
    } else {
        Verdict::Unknown
    }
}

/// The spheres' verdict on the ray `o + t·d` from `oc = centre − o`: the nearest point of the ray
/// (`t ≥ 0`) to the centre inside the inner sphere, outside the outer one, or between.
fn sphere_verdict(oc: DVec3, d: DVec3, inner: f64, outer: f64) -> Verdict {
    let along = oc.dot(d) / d.length_squared();
    let near = (d * along.max(0.0) - oc).length();
    if near <= inner {
        Verdict::Blocked
    } else if near > outer {
        Verdict::Clear
    } else {
        Verdict::Unknown
    }
}

/// Whether the ray `o + t·d`, `t ≥ 0`, meets the box `[lo, hi]` given relative to `o` (slabs, with
/// `inv = 1/d`; an axis the ray runs along must hold the origin).
fn meets_box_relative(lo: DVec3, hi: DVec3, d: DVec3, inv: DVec3) -> bool {
    let (mut enter, mut exit) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k] == 0.0 {
            if lo[k] > 0.0 || hi[k] < 0.0 {
                return false;
            }
            continue;
        }
        let (a, b) = (lo[k] * inv[k], hi[k] * inv[k]);
        enter = enter.max(a.min(b));
        exit = exit.min(a.max(b));
    }
    enter <= exit
}
