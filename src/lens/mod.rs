//! Camera and probe lens models: pixel ↔ camera-frame direction, and per-pixel solid angle.
//!
//! Camera frame: OpenCV's (x right, y down, z forward). Pixel coordinates are continuous, with pixel
//! `(i, j)` covering `[i, i+1) × [j, j+1)` and its centre at `(i + 0.5, j + 0.5)`.

mod dual;
mod equirect;
mod fisheye;
mod pinhole;

pub use dual::DualFisheye;
pub use equirect::Equirect;
pub use fisheye::{Fisheye, FisheyeModel, THETA_MAX_ITERATIONS, THETA_TOLERANCE};
pub use pinhole::{Pinhole, UNDISTORT_MAX_ITERATIONS, UNDISTORT_TOLERANCE};

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// A lens model with the size of the image it forms.
#[derive(Debug, Clone, PartialEq)]
pub struct Lens {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The projection.
    pub model: LensModel,
}

/// The projection of a [`Lens`].
#[derive(Debug, Clone, PartialEq)]
pub enum LensModel {
    /// Perspective with OpenCV distortion.
    Pinhole(Pinhole),
    /// Fisheye (equidistant, equisolid, Kannala–Brandt).
    Fisheye(Fisheye),
    /// Latitude–longitude.
    Equirect(Equirect),
    /// Two back-to-back fisheyes side by side (a consumer 360° camera's raw frame).
    DualFisheye(DualFisheye),
}

/// Sub-pixel grid used for pixels that straddle the edge of a fisheye image circle.
const RIM_SUBDIVISION: u32 = 8;

impl Lens {
    /// Pixel position of camera-frame point or direction `p`; `None` when it is not imaged.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        match &self.model {
            LensModel::Pinhole(m) => m.project(p),
            LensModel::Fisheye(m) => m.project(p),
            LensModel::Equirect(m) => m.project(p),
            LensModel::DualFisheye(m) => m.project(p),
        }
    }

    /// Unit camera-frame direction seen at pixel position `px`; `None` where the lens images nothing.
    pub fn unproject(&self, px: DVec2) -> Option<DVec3> {
        match &self.model {
            LensModel::Pinhole(m) => m.unproject(px),
            LensModel::Fisheye(m) => m.unproject(px),
            LensModel::Equirect(m) => m.unproject(px),
            LensModel::DualFisheye(m) => m.unproject(px),
        }
    }

    /// Solid angle seen by pixel `(x, y)`, steradians: the area on the unit sphere of the quad whose
    /// corners are the unprojected pixel corners (two spherical triangles, Van Oosterom–Strackee).
    /// Pixels that straddle the image circle are split into sub-pixels and only the imaged ones count.
    pub fn pixel_solid_angle(&self, x: u32, y: u32) -> f64 {
        let (x, y) = (f64::from(x), f64::from(y));
        match quad_solid_angle(self, DVec2::new(x, y), 1.0) {
            Some(w) => w,
            None => {
                let step = 1.0 / f64::from(RIM_SUBDIVISION);
                let mut sum = 0.0;
                for j in 0..RIM_SUBDIVISION {
                    for i in 0..RIM_SUBDIVISION {
                        let o = DVec2::new(x + f64::from(i) * step, y + f64::from(j) * step);
                        sum += quad_solid_angle(self, o, step).unwrap_or(0.0);
                    }
                }
                sum
            }
        }
    }
}

/// Solid angle of the square `[o, o + s]²` in pixel space, or `None` if a corner is not imaged.
fn quad_solid_angle(lens: &Lens, o: DVec2, s: f64) -> Option<f64> {
    let a = lens.unproject(o)?;
    let b = lens.unproject(o + DVec2::new(s, 0.0))?;
    let c = lens.unproject(o + DVec2::new(s, s))?;
    let d = lens.unproject(o + DVec2::new(0.0, s))?;
    Some(triangle_solid_angle(a, b, c) + triangle_solid_angle(a, c, d))
}

/// Solid angle of the spherical triangle with unit vertices `a, b, c`:
/// `tan(Ω/2) = |a·(b×c)| / (1 + a·b + b·c + c·a)`.
pub fn triangle_solid_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let num = a.dot(b.cross(c)).abs();
    let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
    2.0 * num.atan2(den)
}

/// A lens as written in calibration files (`calib/*.toml`, pipeline files).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensSpec {
    /// `pinhole`, `equidistant`, `equisolid`, `kannala-brandt` or `equirectangular`.
    pub model: LensKind,
    /// Read the intrinsics (size, K, distortion) from this OpenCV `FileStorage` file (YAML or JSON)
    /// instead; relative to the file that names it. Then leave the fields below out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opencv: Option<std::path::PathBuf>,
    /// Image width, pixels.
    #[serde(default)]
    pub width: u32,
    /// Image height, pixels.
    #[serde(default)]
    pub height: u32,
    /// Focal length x, pixels (unused for equirectangular).
    #[serde(default)]
    pub fx: f64,
    /// Focal length y, pixels.
    #[serde(default)]
    pub fy: f64,
    /// Principal point x, pixels.
    #[serde(default)]
    pub cx: f64,
    /// Principal point y, pixels.
    #[serde(default)]
    pub cy: f64,
    /// Pinhole: OpenCV `[k1, k2, p1, p2, k3, k4, k5, k6]` (4, 5 or 8 values).
    /// Kannala–Brandt: `[k1, k2, k3, k4]`.
    #[serde(default)]
    pub distortion: Vec<f64>,
    /// Fisheye field of view, degrees (the image circle's full angle). Default 180.
    #[serde(default)]
    pub fov_deg: Option<f64>,
}

/// Names of the lens models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LensKind {
    /// Perspective with OpenCV radial–tangential distortion.
    Pinhole,
    /// Fisheye `ρ = θ`.
    Equidistant,
    /// Fisheye `ρ = 2 sin(θ/2)`.
    Equisolid,
    /// OpenCV's fisheye model.
    KannalaBrandt,
    /// Latitude–longitude.
    Equirectangular,
    /// Two equidistant fisheyes back to back, side by side in one frame (a 360° camera's raw
    /// frame): `fx`, `fy`, `cx`, `cy` and `fov_deg` of the front lens in the left half, the back
    /// lens the same in the right half.
    DualFisheye,
}

/// A lens description that does not make a usable lens.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LensError {
    /// Zero image size, or larger than [`crate::bounds::MAX_SIDE`] a side or
    /// [`crate::bounds::MAX_PIXELS`] in all.
    #[error(
        "lens image size {width}x{height} is out of bounds: expected each side in 1..={max_side} and at most {max_pixels} pixels",
        max_side = crate::bounds::MAX_SIDE,
        max_pixels = crate::bounds::MAX_PIXELS
    )]
    EmptyImage {
        /// Width given.
        width: u32,
        /// Height given.
        height: u32,
    },
    /// Non-positive or non-finite focal length.
    #[error("lens focal lengths must be positive and finite, got fx={fx}, fy={fy}")]
    BadFocal {
        /// fx given.
        fx: f64,
        /// fy given.
        fy: f64,
    },
    /// Wrong number of distortion coefficients for the model.
    #[error("{model:?} takes {expected} distortion coefficients, got {got}")]
    Distortion {
        /// The model.
        model: LensKind,
        /// What it accepts.
        expected: &'static str,
        /// How many were given.
        got: usize,
    },
    /// Field of view out of range.
    #[error("fisheye fov_deg must be in (0, 360], got {0}")]
    BadFov(f64),
    /// A non-finite coefficient.
    #[error("lens parameter is not finite: {0}")]
    NotFinite(&'static str),
}

impl LensSpec {
    /// A `model` lens whose size, K and distortion come from the OpenCV file `file` (as
    /// `opencv = "file"` in a pipeline file writes it; see [`crate::calib::resolve_lens`]).
    pub fn from_opencv(model: LensKind, file: impl Into<std::path::PathBuf>) -> Self {
        Self {
            model,
            opencv: Some(file.into()),
            width: 0,
            height: 0,
            fx: 0.0,
            fy: 0.0,
            cx: 0.0,
            cy: 0.0,
            distortion: Vec::new(),
            fov_deg: None,
        }
    }

    /// Check the description and build the lens.
    ///
    /// # Errors
    /// [`LensError`] naming the value that is wrong and what was expected.
    pub fn build(&self) -> Result<Lens, LensError> {
        if crate::bounds::image("lens", self.width.into(), self.height.into()).is_err() {
            return Err(LensError::EmptyImage {
                width: self.width,
                height: self.height,
            });
        }
        if ![self.cx, self.cy].iter().all(|v| v.is_finite()) {
            return Err(LensError::NotFinite("principal point"));
        }
        if !self.distortion.iter().all(|v| v.is_finite()) {
            return Err(LensError::NotFinite("distortion"));
        }
        let focal_ok = self.fx > 0.0 && self.fy > 0.0 && self.fx.is_finite() && self.fy.is_finite();
        if self.model != LensKind::Equirectangular && !focal_ok {
            return Err(LensError::BadFocal {
                fx: self.fx,
                fy: self.fy,
            });
        }
        let fov = self.fov_deg.unwrap_or(180.0);
        if !(fov > 0.0 && fov <= 360.0) {
            return Err(LensError::BadFov(fov));
        }
        let fisheye_lens = |model| Fisheye {
            model,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            max_theta: (0.5 * fov).to_radians(),
        };
        let fisheye = |model| LensModel::Fisheye(fisheye_lens(model));
        let n = self.distortion.len();
        let model = match self.model {
            LensKind::Pinhole => {
                if ![0, 4, 5, 8].contains(&n) {
                    return Err(LensError::Distortion {
                        model: self.model,
                        expected: "0, 4, 5 or 8",
                        got: n,
                    });
                }
                let mut distortion = [0.0; 8];
                distortion[..n].copy_from_slice(&self.distortion);
                LensModel::Pinhole(Pinhole {
                    fx: self.fx,
                    fy: self.fy,
                    cx: self.cx,
                    cy: self.cy,
                    distortion,
                })
            }
            LensKind::Equidistant | LensKind::Equisolid if n != 0 => {
                return Err(LensError::Distortion {
                    model: self.model,
                    expected: "0",
                    got: n,
                });
            }
            LensKind::Equidistant => fisheye(FisheyeModel::Equidistant),
            LensKind::Equisolid => fisheye(FisheyeModel::Equisolid),
            LensKind::KannalaBrandt => {
                if n != 4 && n != 0 {
                    return Err(LensError::Distortion {
                        model: self.model,
                        expected: "4",
                        got: n,
                    });
                }
                let mut k = [0.0; 4];
                k[..n].copy_from_slice(&self.distortion);
                fisheye(FisheyeModel::KannalaBrandt(k))
            }
            LensKind::DualFisheye if n != 0 => {
                return Err(LensError::Distortion {
                    model: self.model,
                    expected: "0",
                    got: n,
                });
            }
            LensKind::DualFisheye => LensModel::DualFisheye(DualFisheye {
                lens: fisheye_lens(FisheyeModel::Equidistant),
                half_width: 0.5 * f64::from(self.width),
            }),
            LensKind::Equirectangular => LensModel::Equirect(Equirect {
                width: f64::from(self.width),
                height: f64::from(self.height),
            }),
        };
        Ok(Lens {
            width: self.width,
            height: self.height,
            model,
        })
    }
}
