//! The camera's pose in the board's frame from its ordered corners.
//!
//! The pose starts from the board's homography ([`super::homography::start_from_homography`],
//! Zhang 2000) and is refined by Levenberg–Marquardt on the pixel reprojection error through
//! the pipeline's lens, distortion included: six parameters, `R ← exp([ω]ₓ)·R` and `t`, with a
//! numerical Jacobian.

use super::homography::start_from_homography;
use super::lattice::BoardCorners;
use crate::lens::Lens;
use glam::{DMat3, DVec2, DVec3};

/// A recovered pose: board frame → camera frame (OpenCV's `R`, `t`: `x_cam = R·x_board + t`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerPose {
    /// `R`.
    pub rotation: DMat3,
    /// `t`, metres.
    pub translation: DVec3,
    /// RMS reprojection error over the corners, pixels.
    pub rms_px: f64,
    /// Corners it was solved from.
    pub corners: usize,
}

impl MarkerPose {
    /// The camera centre in the board's frame, `−Rᵀ t`.
    pub fn camera_position(&self) -> DVec3 {
        -(self.rotation.transpose() * self.translation)
    }

    /// `[camera.pose]` for a pipeline file whose scene frame is the board's.
    pub fn to_toml(&self) -> String {
        let r = self.rotation.transpose(); // rows of R are the columns of Rᵀ
        let row = |v: DVec3| format!("[{:.9}, {:.9}, {:.9}]", v.x, v.y, v.z);
        format!(
            "[camera.pose]\nrotation = [{}, {}, {}]\ntranslation = [{:.6}, {:.6}, {:.6}]\n",
            row(r.x_axis),
            row(r.y_axis),
            row(r.z_axis),
            self.translation.x,
            self.translation.y,
            self.translation.z
        )
    }
}

fn rodrigues(w: DVec3) -> DMat3 {
    let a = w.length();
    if a < 1e-15 {
        return DMat3::IDENTITY;
    }
    DMat3::from_axis_angle(w / a, a)
}

fn residuals(lens: &Lens, c: &BoardCorners, r: &DMat3, t: DVec3, out: &mut Vec<f64>) -> bool {
    out.clear();
    for (px, b) in c.image.iter().zip(&c.board) {
        let p = *r * DVec3::new(b.x, b.y, 0.0) + t;
        let Some(q) = lens.project(p) else {
            return false;
        };
        let d: DVec2 = q - *px;
        out.push(d.x);
        out.push(d.y);
    }
    true
}

/// Solve the pose of `corners` seen through `lens`. `None` if the start is degenerate or the
/// board falls behind the camera.
pub fn solve_pose(lens: &Lens, corners: &BoardCorners) -> Option<MarkerPose> {
    let (mut r, mut t) = start_from_homography(&corners.homography);
    if !(r.is_finite() && t.is_finite()) {
        return None;
    }
    let mut res = Vec::new();
    if !residuals(lens, corners, &r, t, &mut res) {
        return None;
    }
    let cost = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
    let mut current = cost(&res);
    let mut mu = 1e-3;
    let m = res.len();
    let mut jac = nalgebra::DMatrix::<f64>::zeros(m, 6);
    let mut probe = Vec::new();
    for _ in 0..50 {
        let step = |k: usize, e: f64| -> (DMat3, DVec3) {
            let mut d = [0.0; 6];
            d[k] = e;
            (
                rodrigues(DVec3::new(d[0], d[1], d[2])) * r,
                t + DVec3::new(d[3], d[4], d[5]),
            )
        };
        for k in 0..6 {
            let e = if k < 3 {
                1e-7
            } else {
                1e-7 * t.length().max(1e-3)
            };
            let (rp, tp) = step(k, e);
            if !residuals(lens, corners, &rp, tp, &mut probe) {
                return None;
            }
            for i in 0..m {
                jac[(i, k)] = (probe[i] - res[i]) / e;
            }
        }
        let jt = jac.transpose();
        let jtj = &jt * &jac;
        let g = &jt * nalgebra::DVector::from_column_slice(&res);
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj.clone();
            for k in 0..6 {
                a[(k, k)] *= 1.0 + mu;
            }
            let Some(delta) = a.lu().solve(&(-&g)) else {
                mu *= 10.0;
                continue;
            };
            let rn = rodrigues(DVec3::new(delta[0], delta[1], delta[2])) * r;
            let tn = t + DVec3::new(delta[3], delta[4], delta[5]);
            if residuals(lens, corners, &rn, tn, &mut probe) && cost(&probe) < current {
                let small = delta.norm() < 1e-12;
                r = rn;
                t = tn;
                std::mem::swap(&mut res, &mut probe);
                current = cost(&res);
                mu = (mu * 0.3).max(1e-9);
                improved = !small;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Some(MarkerPose {
        rotation: r,
        translation: t,
        rms_px: (current / (m / 2).max(1) as f64).sqrt(),
        corners: m / 2,
    })
}
