//! Pinhole camera with OpenCV's radial–tangential ("plumb bob", optionally rational) distortion.
//!
//! For a point `(X, Y, Z)` in the camera frame (x right, y down, z forward, `Z > 0`):
//!
//! ```text
//! x = X/Z,  y = Y/Z,  r² = x² + y²
//! radial = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)
//! x' = x·radial + 2 p1 x y + p2 (r² + 2x²)
//! y' = y·radial + p1 (r² + 2y²) + 2 p2 x y
//! u = fx x' + cx,   v = fy y' + cy
//! ```
//!
//! Unprojection inverts the distortion with Newton's method on `(x, y)`.

use glam::{DVec2, DVec3};

/// Newton iterations allowed when undistorting a point.
pub const UNDISTORT_MAX_ITERATIONS: usize = 30;
/// Convergence tolerance of the undistortion, in normalized image coordinates (≈ 1e-9 px at f = 1000).
pub const UNDISTORT_TOLERANCE: f64 = 1e-12;

/// Pinhole intrinsics with OpenCV distortion coefficients `[k1, k2, p1, p2, k3, k4, k5, k6]`
/// (missing ones are zero).
#[derive(Debug, Clone, PartialEq)]
pub struct Pinhole {
    /// Focal lengths in pixels.
    pub fx: f64,
    /// Focal length in y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3, k4, k5, k6]`.
    pub distortion: [f64; 8],
}

impl Pinhole {
    /// Distort normalized coordinates `(x, y)`.
    pub fn distort(&self, p: DVec2) -> DVec2 {
        let [k1, k2, p1, p2, k3, k4, k5, k6] = self.distortion;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6));
        let radial = num / den;
        DVec2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Invert [`Self::distort`]; `None` if Newton's method does not converge.
    pub fn undistort(&self, target: DVec2) -> Option<DVec2> {
        const H: f64 = 1e-7;
        let mut p = target;
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            let f = self.distort(p) - target;
            if f.length() < UNDISTORT_TOLERANCE {
                return Some(p);
            }
            let jx = (self.distort(p + DVec2::new(H, 0.0)) - self.distort(p - DVec2::new(H, 0.0)))
                / (2.0 * H);
            let jy = (self.distort(p + DVec2::new(0.0, H)) - self.distort(p - DVec2::new(0.0, H)))
                / (2.0 * H);
            let det = jx.x * jy.y - jy.x * jx.y;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            let step = DVec2::new(
                (jy.y * f.x - jy.x * f.y) / det,
                (-jx.y * f.x + jx.x * f.y) / det,
            );
            p -= step;
            if !p.is_finite() {
                return None;
            }
        }
        ((self.distort(p) - target).length() < 1e-9).then_some(p)
    }

    /// Pixel of camera-frame point `p`; `None` when it is not in front of the camera.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        if p.z.is_nan() || p.z <= 0.0 {
            return None;
        }
        let d = self.distort(DVec2::new(p.x / p.z, p.y / p.z));
        Some(DVec2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy))
    }

    /// Unit camera-frame ray through pixel position `px`.
    pub fn unproject(&self, px: DVec2) -> Option<DVec3> {
        let d = DVec2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        let u = self.undistort(d)?;
        Some(DVec3::new(u.x, u.y, 1.0).normalize())
    }
}
