//! Dual fisheye: the two back-to-back lenses of a consumer 360° camera, side by side in one frame
//! as such cameras write it (Ricoh Theta, Insta360 and the like, before their own stitching).
//!
//! The left half is the front lens, looking along the camera frame's +z; the right half is the
//! back lens, looking along −z, turned half a turn about the camera's y (its image's right is the
//! camera's −x). Both halves are one fisheye model with the same intrinsics, the back one's
//! principal point half the frame's width further right:
//!
//! ```text
//! front (d.z ≥ 0):  px = F(d)                              in the left half
//! back  (d.z < 0):  px = F((−d.x, d.y, −d.z)) + (W/2, 0)   in the right half
//! ```
//!
//! Each lens is taken for its own hemisphere only (a direction is imaged by the lens it faces),
//! so the overlap of lenses wider than 180° counts once and the frame's solid angles sum to 4π.

use super::Fisheye;
use glam::{DVec2, DVec3};

/// Two back-to-back fisheyes in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct DualFisheye {
    /// The front lens, in the left half's pixel coordinates.
    pub lens: Fisheye,
    /// Half the frame's width, pixels: where the back lens's half starts.
    pub half_width: f64,
}

impl DualFisheye {
    /// Pixel of camera-frame direction `d`.
    pub fn project(&self, d: DVec3) -> Option<DVec2> {
        if d.z >= 0.0 {
            self.lens.project(d).filter(|p| p.x < self.half_width)
        } else {
            let p = self.lens.project(DVec3::new(-d.x, d.y, -d.z))?;
            (p.x < self.half_width).then(|| p + DVec2::new(self.half_width, 0.0))
        }
    }

    /// Unit camera-frame direction at pixel position `px`; `None` outside the image circles or
    /// beyond its lens's own hemisphere.
    pub fn unproject(&self, px: DVec2) -> Option<DVec3> {
        if px.x < self.half_width {
            self.lens.unproject(px).filter(|d| d.z >= 0.0)
        } else {
            let d = self
                .lens
                .unproject(px - DVec2::new(self.half_width, 0.0))
                .filter(|d| d.z > 0.0)?;
            Some(DVec3::new(-d.x, d.y, -d.z))
        }
    }
}
