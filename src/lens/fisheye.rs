//! Fisheye models for light probes.
//!
//! A camera-frame direction at angle `θ` from the optical axis (+z) and azimuth `ψ` in the image plane
//! lands at radius `ρ(θ)` (in focal-length units) from the principal point:
//!
//! ```text
//! equidistant:     ρ = θ
//! equisolid:       ρ = 2 sin(θ/2)
//! Kannala–Brandt:  ρ = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)      (OpenCV's cv::fisheye)
//! u = fx ρ cos ψ + cx,   v = fy ρ sin ψ + cy
//! ```
//!
//! Directions with `θ > fov/2` are outside the image circle: they neither project nor unproject.

use glam::{DVec2, DVec3};

/// Newton iterations allowed when inverting `ρ(θ)`.
pub const THETA_MAX_ITERATIONS: usize = 30;
/// Convergence tolerance on `θ`, radians.
pub const THETA_TOLERANCE: f64 = 1e-13;

/// Radial mapping of a fisheye lens.
#[derive(Debug, Clone, PartialEq)]
pub enum FisheyeModel {
    /// `ρ = θ`.
    Equidistant,
    /// `ρ = 2 sin(θ/2)`.
    Equisolid,
    /// `ρ = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸)`.
    KannalaBrandt([f64; 4]),
}

/// A fisheye lens: radial model, intrinsics and the half angle of its image circle.
#[derive(Debug, Clone, PartialEq)]
pub struct Fisheye {
    /// Radial model.
    pub model: FisheyeModel,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Largest angle from the optical axis that the lens images, radians (`fov/2`).
    pub max_theta: f64,
}

impl Fisheye {
    /// `ρ(θ)` in focal-length units.
    pub fn rho(&self, theta: f64) -> f64 {
        match &self.model {
            FisheyeModel::Equidistant => theta,
            FisheyeModel::Equisolid => 2.0 * (0.5 * theta).sin(),
            FisheyeModel::KannalaBrandt([k1, k2, k3, k4]) => {
                let t2 = theta * theta;
                theta * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            }
        }
    }

    fn drho(&self, theta: f64) -> f64 {
        match &self.model {
            FisheyeModel::Equidistant => 1.0,
            FisheyeModel::Equisolid => (0.5 * theta).cos(),
            FisheyeModel::KannalaBrandt([k1, k2, k3, k4]) => {
                let t2 = theta * theta;
                1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
            }
        }
    }

    /// Invert `ρ(θ)` on `[0, max_theta]`; `None` when `rho` lies outside the image circle.
    pub fn theta_of(&self, rho: f64) -> Option<f64> {
        if !(rho.is_finite() && rho >= 0.0) || rho > self.rho(self.max_theta) * (1.0 + 1e-12) {
            return None;
        }
        let mut theta = match &self.model {
            FisheyeModel::Equidistant => return Some(rho),
            FisheyeModel::Equisolid => return Some(2.0 * (0.5 * rho).clamp(-1.0, 1.0).asin()),
            FisheyeModel::KannalaBrandt(_) => rho,
        };
        for _ in 0..THETA_MAX_ITERATIONS {
            let step = (self.rho(theta) - rho) / self.drho(theta);
            theta = (theta - step).clamp(0.0, self.max_theta);
            if step.abs() < THETA_TOLERANCE {
                return Some(theta);
            }
        }
        ((self.rho(theta) - rho).abs() < 1e-9).then_some(theta)
    }

    /// Pixel of camera-frame direction `d`; `None` outside the image circle (this includes every
    /// direction behind the camera when the field of view is at most 180°).
    pub fn project(&self, d: DVec3) -> Option<DVec2> {
        let len = d.length();
        if !(len > 0.0 && len.is_finite()) {
            return None;
        }
        let theta = (d.z / len).clamp(-1.0, 1.0).acos();
        if theta > self.max_theta {
            return None;
        }
        let rxy = d.x.hypot(d.y);
        let rho = self.rho(theta);
        let (c, s) = if rxy > 0.0 {
            (d.x / rxy, d.y / rxy)
        } else {
            (1.0, 0.0)
        };
        Some(DVec2::new(
            self.fx * rho * c + self.cx,
            self.fy * rho * s + self.cy,
        ))
    }

    /// Unit camera-frame direction imaged at pixel position `px`; `None` outside the image circle.
    pub fn unproject(&self, px: DVec2) -> Option<DVec3> {
        let m = DVec2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        let rho = m.length();
        let theta = self.theta_of(rho)?;
        let (c, s) = if rho > 0.0 {
            (m.x / rho, m.y / rho)
        } else {
            (1.0, 0.0)
        };
        let st = theta.sin();
        Some(DVec3::new(st * c, st * s, theta.cos()))
    }
}
