//! The real scene camera: lens model plus pose in the scene frame.

use crate::calib::{CalibError, camera_to_scene, resolve_lens};
use crate::lens::{Lens, LensSpec};
use glam::{DMat3, DVec2, DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Camera pose as written in the pipeline file: either a look-at (position, look_at, up) or
/// OpenCV extrinsics (`X_cam = R·X_scene + t`, `rotation` row-major).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Camera centre, scene frame, metres.
    #[serde(default)]
    pub position: Option<[f64; 3]>,
    /// A scene point at the centre of view.
    #[serde(default)]
    pub look_at: Option<[f64; 3]>,
    /// Scene direction that appears up in the image. Default `[0, 0, 1]`.
    #[serde(default)]
    pub up: Option<[f64; 3]>,
    /// OpenCV `R` (scene → camera), rows.
    #[serde(default)]
    pub rotation: Option<[[f64; 3]; 3]>,
    /// OpenCV `t`, metres.
    #[serde(default)]
    pub translation: Option<[f64; 3]>,
}

/// The camera section of a pipeline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Intrinsics.
    pub lens: LensSpec,
    /// Extrinsics.
    pub pose: PoseSpec,
}

/// A posed camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// The lens.
    pub lens: Lens,
    /// Camera frame → scene frame rotation (columns: right, down, forward).
    pub to_scene: DMat3,
    /// Camera centre in the scene frame.
    pub position: DVec3,
}

impl CameraSpec {
    /// Build the camera; `origin` is the file the spec came from (for relative paths and messages).
    ///
    /// # Errors
    /// [`CalibError`] when the lens or the pose is invalid.
    pub fn build(&self, origin: &Path) -> Result<Camera, CalibError> {
        let lens = resolve_lens(&self.lens, origin)?;
        let bad = |why: &str| CalibError::BadValue {
            path: origin.to_path_buf(),
            key: "camera.pose".into(),
            why: why.into(),
        };
        let p = &self.pose;
        let (to_scene, position) = match (p.position, p.look_at, p.rotation, p.translation) {
            (Some(pos), Some(at), None, None) => {
                let pos = DVec3::from(pos);
                let up = DVec3::from(p.up.unwrap_or([0.0, 0.0, 1.0]));
                let m = camera_to_scene(DVec3::from(at) - pos, up).ok_or_else(|| {
                    bad("look_at must differ from position and the view must not be parallel to up")
                })?;
                (m, pos)
            }
            (None, None, Some(r), Some(t)) => {
                let r = DMat3::from_cols_array_2d(&r).transpose();
                if !r.is_finite() || (r.determinant() - 1.0).abs() > 1e-6 {
                    return Err(bad("rotation must be a proper rotation matrix (det = 1)"));
                }
                let to_scene = r.transpose();
                (to_scene, -(to_scene * DVec3::from(t)))
            }
            _ => {
                return Err(bad(
                    "give either position + look_at (+ up) or rotation + translation",
                ));
            }
        };
        if !position.is_finite() {
            return Err(bad("position is not finite"));
        }
        Ok(Camera {
            lens,
            to_scene,
            position,
        })
    }
}

impl Camera {
    /// Unit scene-frame direction of the primary ray through pixel position `px`.
    pub fn ray(&self, px: DVec2) -> Option<Vec3> {
        self.lens
            .unproject(px)
            .map(|d| (self.to_scene * d).as_vec3())
    }

    /// Pixel where scene point `p` is imaged.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        self.lens
            .project(self.to_scene.transpose() * (p - self.position))
    }

    /// Width and height of the image, pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.lens.width, self.lens.height)
    }
}
