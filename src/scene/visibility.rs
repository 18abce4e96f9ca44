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

/// The cones in which the virtual object, and the real scene, may block light at a point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OccluderCones {
    /// Around the object's parts.
    pub object: Vec<Cone>,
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
                .map(|(_, s)| {
                    Cone::towards_sphere(pos, s.centre.as_dvec3(), f64::from(s.radius) * 1.0001)
                })
                .collect::<Vec<_>>()
        };
        let (own_object, own_proxy) = match p.kind {
            SurfaceKind::Object(i) => (Some(i), None),
            SurfaceKind::Proxy(i) => (None, Some(i)),
            SurfaceKind::Ground => (None, None),
        };
        OccluderCones {
            object: cones(self.object.bounds(), &self.object_convex, own_object),
            real: cones(self.proxies.bounds(), &self.proxy_convex, own_proxy),
            ground_below: p.kind != SurfaceKind::Ground,
        }
    }
}
