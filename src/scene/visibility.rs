//! Where light can be blocked: cones of directions around each occluding part, seen from a point.
//!
//! Outside these cones a direction is unoccluded, so the bake and the truth renderer trace shadow rays
//! only inside them. Both call [`Scene::occluder_cones`], so they make the same choices.

use super::{Scene, SurfaceKind, SurfacePoint};
use glam::DVec3;

/// A cone of directions: every direction within `half_angle` radians of `axis` (unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cone {
    /// Unit axis.
    pub axis: DVec3,
    /// Half angle, radians; `π` means every direction.
    pub half_angle: f64,
}

impl Cone {
    /// Cone from `p` around a bounding sphere (everything if `p` is inside it).
    pub fn towards_sphere(p: DVec3, centre: DVec3, radius: f64) -> Self {
        let to = centre - p;
        let d = to.length();
        if d <= radius || d == 0.0 {
            return Self {
                axis: DVec3::Z,
                half_angle: std::f64::consts::PI,
            };
        }
        Self {
            axis: to / d,
            half_angle: (radius / d).asin(),
        }
    }
}

/// A `(z, φ)` range holding every direction from a point to a box: `z = ω_z ∈ [z_lo, z_hi]`,
/// and, unless the point lies over or under the box (then every azimuth), `φ` within
/// `half_width` of `phi_mid`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionBox {
    /// Lowest `ω_z`.
    pub z_lo: f64,
    /// Highest `ω_z`.
    pub z_hi: f64,
    /// Middle azimuth, radians.
    pub phi_mid: f64,
    /// Half the azimuth span, radians (`π`: every azimuth).
    pub half_width: f64,
}

impl DirectionBox {
    /// Slack on both ranges, far above their f64 rounding and the f32 rounding of a ray's
    /// direction (≈ 10⁻⁷).
    const SLACK: f64 = 1e-6;

    /// Every direction.
    pub const EVERYTHING: Self = Self {
        z_lo: -1.0,
        z_hi: 1.0,
        phi_mid: 0.0,
        half_width: std::f64::consts::PI,
    };

    /// The directions from `p` to the box `[lo, hi]` (every direction if `p` is inside it).
    ///
    /// `ω_z = (b_z − p_z)/|b − p|` over `b` in the box: the numerator spans `[lo_z − p_z,
    /// hi_z − p_z]` and the distance `[d_min, d_max]` (nearest point, farthest corner), which
    /// bound the quotient. Seen from outside its footprint, the box's azimuths are those of its
    /// four footprint corners, a range under π.
    pub fn towards_box(p: DVec3, lo: DVec3, hi: DVec3) -> Self {
        let d_min = (p.clamp(lo, hi) - p).length();
        if d_min <= 0.0 {
            return Self::EVERYTHING;
        }
        let d_max = (0..8)
            .map(|k| {
                let c = DVec3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                );
                (c - p).length()
            })
            .fold(0.0, f64::max);
        let (n_lo, n_hi) = (lo.z - p.z, hi.z - p.z);
        let z_lo = if n_lo >= 0.0 {
            n_lo / d_max
        } else {
            n_lo / d_min
        };
        let z_hi = if n_hi >= 0.0 {
            n_hi / d_min
        } else {
            n_hi / d_max
        };
        let inside_footprint = (lo.x..=hi.x).contains(&p.x) && (lo.y..=hi.y).contains(&p.y);
        let (phi_mid, half_width) = if inside_footprint {
            (0.0, std::f64::consts::PI)
        } else {
            let centre = 0.5 * (lo + hi) - p;
            let mid = centre.y.atan2(centre.x);
            let (mut a, mut b) = (0.0f64, 0.0f64);
            for (x, y) in [(lo.x, lo.y), (hi.x, lo.y), (lo.x, hi.y), (hi.x, hi.y)] {
                let d = wrap((y - p.y).atan2(x - p.x) - mid);
                a = a.min(d);
                b = b.max(d);
            }
            (mid + 0.5 * (a + b), 0.5 * (b - a) + Self::SLACK)
        };
        Self {
            z_lo: (z_lo - Self::SLACK).max(-1.0),
            z_hi: (z_hi + Self::SLACK).min(1.0),
            phi_mid,
            half_width,
        }
    }

    /// Whether some direction of `cell` may lie in the range.
    pub fn overlaps(&self, cell: &crate::dome::CellBounds) -> bool {
        if cell.z_bottom > self.z_hi || cell.z_top < self.z_lo {
            return false;
        }
        if self.half_width >= std::f64::consts::PI {
            return true;
        }
        let half = 0.5 * cell.phi_width;
        wrap(cell.phi_start + half - self.phi_mid).abs() <= half + self.half_width
    }
}

/// `a` wrapped into `[−π, π]`.
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * (a / t).round()
}

/// The cones in which the virtual object, and the real scene, may block light at a point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OccluderCones {
    /// Around the object's parts.
    pub object: Vec<Cone>,
    /// The part each of `object`'s cones is around.
    pub object_parts: Vec<u32>,
    /// The directions to each of those parts' bounding boxes, as `(z, φ)` ranges: tighter than a
    /// cone for a flat or long part (a seat, a leg, a ring on the floor).
    pub object_boxes: Vec<DirectionBox>,
    /// Around proxy parts of real occluders.
    pub real: Vec<Cone>,
    /// Whether the point is off the ground, so that the ground can block directions below z = 0.
    pub ground_below: bool,
}

impl OccluderCones {
    /// Whether unit direction `d` lies in some cone (object or real), or below the ground: the
    /// only directions a shadow ray must be traced for.
    pub fn contains(&self, d: DVec3) -> bool {
        self.object
            .iter()
            .chain(&self.real)
            .any(|c| d.dot(c.axis) >= c.half_angle.cos())
            || (self.ground_below && d.z < 0.0)
    }
}

impl Scene {
    /// Cones of possible occlusion at surface point `p`. A convex part never occludes its own surface
    /// (rays leave it outwards), so it is left out for points on it.
    pub fn occluder_cones(&self, p: &SurfacePoint) -> OccluderCones {
        let pos = p.ray_origin().as_dvec3();
        let cones = |bounds: &[super::Sphere], convex: &[bool], own: Option<u32>| {
            bounds
                .iter()
                .enumerate()
                .filter(|(i, _)| !(own == Some(*i as u32) && convex[*i]))
                .map(|(i, s)| {
                    let c = Cone::towards_sphere(
                        pos,
                        s.centre.as_dvec3(),
                        f64::from(s.radius) * 1.0001,
                    );
                    (i as u32, c)
                })
                .unzip::<_, _, Vec<u32>, Vec<Cone>>()
        };
        let (own_object, own_proxy) = match p.kind {
            SurfaceKind::Object(i) => (Some(i), None),
            SurfaceKind::Proxy(i) => (None, Some(i)),
            SurfaceKind::Ground => (None, None),
        };
        let (object_parts, object) = cones(self.object.bounds(), &self.object_convex, own_object);
        // On the object, every direction of a part's cone: there a cell traced for another part
        // also tests the point's own part (its smooth normals let a ray graze back into it), and
        // a tighter range would trace fewer such cells.
        let object_boxes = object_parts
            .iter()
            .map(|&k| match &self.object.occluders()[k as usize] {
                _ if own_object.is_some() => DirectionBox::EVERYTHING,
                Some(o) => {
                    let (lo, hi) = o.bounding_box();
                    DirectionBox::towards_box(pos, lo, hi)
                }
                None => DirectionBox::EVERYTHING,
            })
            .collect();
        OccluderCones {
            object,
            object_parts,
            object_boxes,
            real: cones(self.proxies.bounds(), &self.proxy_convex, own_proxy).1,
            ground_below: p.kind != SurfaceKind::Ground,
        }
    }
}
