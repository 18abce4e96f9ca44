//! Equirectangular (latitude–longitude) images: 360° cameras and HDRI environment files.
//!
//! Pixel `(u, v)` of a `W × H` image maps to longitude `λ = 2π u/W − π` and latitude
//! `β = π/2 − π v/H`. In the lens's own frame (OpenCV-like: z forward at the image centre, y down,
//! x right) the direction is `(cos β sin λ, −sin β, cos β cos λ)`. A rotation takes it to the scene.

use glam::{DVec2, DVec3};
use std::f64::consts::{PI, TAU};

/// An equirectangular image of the whole sphere.
#[derive(Debug, Clone, PartialEq)]
pub struct Equirect {
    /// Image width, pixels (360° of longitude).
    pub width: f64,
    /// Image height, pixels (180° of latitude).
    pub height: f64,
}

impl Equirect {
    /// Pixel of lens-frame direction `d` (every non-zero direction projects).
    pub fn project(&self, d: DVec3) -> Option<DVec2> {
        let len = d.length();
        if !(len > 0.0 && len.is_finite()) {
            return None;
        }
        let d = d / len;
        let lon = d.x.atan2(d.z);
        let lat = (-d.y).clamp(-1.0, 1.0).asin();
        Some(DVec2::new(
            (lon + PI) / TAU * self.width,
            (0.5 * PI - lat) / PI * self.height,
        ))
    }

    /// Unit lens-frame direction at pixel position `px`; `None` above or below the image.
    pub fn unproject(&self, px: DVec2) -> Option<DVec3> {
        if !(px.y >= 0.0 && px.y <= self.height && px.x.is_finite()) {
            return None;
        }
        let lon = px.x / self.width * TAU - PI;
        let lat = 0.5 * PI - px.y / self.height * PI;
        Some(DVec3::new(
            lat.cos() * lon.sin(),
            -lat.sin(),
            lat.cos() * lon.cos(),
        ))
    }
}
