//! One pose from several frames of a still camera (`relight calib pose DIR`): the frames' poses
//! averaged, with their spread.
//!
//! The mean rotation is the rotation nearest the sum of the frames' `R` (the chordal L2 mean,
//! exact to second order in the frames' differences, which are a few hundredths of a degree for a
//! camera that does not move); the mean translation is the mean of the `t`. The spread says how
//! well the frames agree: the RMS distance of their camera centres from the mean pose's, and the
//! largest angle between a frame's rotation and the mean.

use super::homography::nearest_rotation;
use super::pose::MarkerPose;
use glam::{DMat3, DVec3};

/// The frames' mean pose and how far they spread about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSpread {
    /// The mean pose (its `rms_px` the RMS over every frame's corners, `corners` their sum).
    pub pose: MarkerPose,
    /// Frames averaged.
    pub frames: usize,
    /// RMS distance of the frames' camera centres from the mean's, metres.
    pub position_rms_m: f64,
    /// Largest angle between a frame's rotation and the mean, degrees.
    pub rotation_max_deg: f64,
}

/// The mean of `poses` (of one still camera), `None` if there are none.
pub fn mean_pose(poses: &[MarkerPose]) -> Option<PoseSpread> {
    let n = poses.len();
    if n == 0 {
        return None;
    }
    let sum = poses.iter().fold(DMat3::ZERO, |a, p| a + p.rotation);
    let rotation = nearest_rotation(sum);
    let translation = poses.iter().map(|p| p.translation).sum::<DVec3>() / n as f64;
    let corners: usize = poses.iter().map(|p| p.corners).sum();
    let sq: f64 = poses
        .iter()
        .map(|p| p.rms_px * p.rms_px * p.corners as f64)
        .sum();
    let pose = MarkerPose {
        rotation,
        translation,
        rms_px: (sq / corners.max(1) as f64).sqrt(),
        corners,
    };
    let centre = pose.camera_position();
    let position_rms_m = (poses
        .iter()
        .map(|p| (p.camera_position() - centre).length_squared())
        .sum::<f64>()
        / n as f64)
        .sqrt();
    let rotation_max_deg = poses
        .iter()
        .map(|p| angle_between(&p.rotation, &rotation).to_degrees())
        .fold(0.0, f64::max);
    Some(PoseSpread {
        pose,
        frames: n,
        position_rms_m,
        rotation_max_deg,
    })
}

/// The angle of the rotation `a·bᵀ`, radians: `acos((tr − 1)/2)`.
fn angle_between(a: &DMat3, b: &DMat3) -> f64 {
    let m = *a * b.transpose();
    let trace = m.x_axis.x + m.y_axis.y + m.z_axis.z;
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(axis_angle: DVec3, t: DVec3) -> MarkerPose {
        MarkerPose {
            rotation: DMat3::from_axis_angle(axis_angle.normalize(), axis_angle.length()),
            translation: t,
            rms_px: 0.2,
            corners: 54,
        }
    }

    #[test]
    fn the_mean_of_two_poses_lies_between_them() {
        // Turned ±0.1° about x and moved ±1 mm along x: the mean is the unturned, unmoved pose,
        // the spread the 0.1° each is off and their camera centres' distance from it.
        let d = 0.1f64.to_radians();
        let t = DVec3::new(0.0, 0.0, 1.0);
        let a = pose(DVec3::new(d, 0.0, 0.0), t + DVec3::new(0.001, 0.0, 0.0));
        let b = pose(DVec3::new(-d, 0.0, 0.0), t - DVec3::new(0.001, 0.0, 0.0));
        let m = mean_pose(&[a, b]).unwrap();
        assert!((m.pose.rotation - DMat3::IDENTITY).abs_diff_eq(DMat3::ZERO, 1e-12));
        assert!((m.pose.translation - t).length() < 1e-12);
        assert!((m.rotation_max_deg - 0.1).abs() < 1e-6, "{m:?}");
        let expect = (a.camera_position() - m.pose.camera_position()).length();
        assert!((m.position_rms_m - expect).abs() < 1e-12, "{m:?}");
        assert_eq!((m.frames, m.pose.corners), (2, 108));
        assert!(mean_pose(&[]).is_none());
    }
}
