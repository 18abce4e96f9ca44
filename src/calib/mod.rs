//! Calibration files: lens intrinsics (ours in TOML, or OpenCV's `FileStorage` YAML/JSON) and the
//! orientation of a light probe in the scene frame.
//!
//! A probe calibration (`calib/demo-probe.toml`):
//!
//! ```toml
//! [lens]
//! model = "equidistant"      # or equisolid, kannala-brandt, pinhole, equirectangular
//! width = 512
//! height = 512
//! fx = 162.97
//! fy = 162.97
//! cx = 256.0
//! cy = 256.0
//! fov_deg = 180.0
//! # opencv = "probe.yml"     # read size, K and D from OpenCV's calibration output instead
//!
//! [orientation]              # which scene directions the probe's optical axis and image "up" face
//! optical_axis = [0.0, 0.0, 1.0]
//! image_up = [0.0, 1.0, 0.0]
//! ```

pub mod marker;
mod opencv;
pub mod response;

pub use opencv::{FsValue, OpenCvIntrinsics, read_file_storage, read_intrinsics};

use crate::lens::{Lens, LensError, LensKind, LensSpec};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Errors reading calibration.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The file could not be read.
    #[error("cannot read calibration file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML/YAML/JSON.
    #[error("cannot parse calibration file {path}: {why}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        why: String,
    },
    /// A required key is absent.
    #[error("calibration file {path} has no {what} (looked for: {tried})")]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// What was looked for.
        what: String,
        /// The key names tried.
        tried: String,
    },
    /// A key has the wrong shape or value.
    #[error("calibration file {path}: {key}: {why}")]
    BadValue {
        /// The file.
        path: PathBuf,
        /// The key.
        key: String,
        /// What is wrong and what was expected.
        why: String,
    },
    /// The lens description is inconsistent.
    #[error("calibration {path}: {source}")]
    Lens {
        /// The file (or pipeline file) that described the lens.
        path: PathBuf,
        /// What is wrong.
        source: LensError,
    },
}

/// Orientation of a camera in the scene frame, given by two scene directions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Orientation {
    /// Scene direction of the optical axis (camera +z).
    pub optical_axis: [f64; 3],
    /// Scene direction that appears "up" in the image (camera −y); need not be exactly
    /// perpendicular to the axis.
    pub image_up: [f64; 3],
}

impl Orientation {
    /// Rotation taking camera-frame vectors to the scene frame, or `None` for degenerate input.
    pub fn camera_to_scene(&self) -> Option<DMat3> {
        camera_to_scene(DVec3::from(self.optical_axis), DVec3::from(self.image_up))
    }
}

/// Rotation whose columns are the camera's x (right), y (down) and z (forward) axes in the scene frame,
/// for a camera looking along `forward` with `up` appearing up in the image.
pub fn camera_to_scene(forward: DVec3, up: DVec3) -> Option<DMat3> {
    let z = forward.try_normalize()?;
    let x = z.cross(up).try_normalize()?;
    let y = z.cross(x);
    Some(DMat3::from_cols(x, y, z))
}

/// A probe calibration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeCalibFile {
    /// The probe's lens.
    pub lens: LensSpec,
    /// Its orientation in the scene frame.
    pub orientation: Orientation,
    /// How its pixel values relate to the scene camera's linear units.
    #[serde(default)]
    pub radiometry: Radiometry,
    /// Its response curve (`relight calib response`); absent: 8-bit frames are sRGB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub response: Option<ResponseSpec>,
}

/// `[response]` of a probe calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResponseSpec {
    /// The curve's CSV ([`response::ResponseCurve::write_csv`]), relative to the calibration file.
    pub file: PathBuf,
}

/// Probe pixel values → radiance in the scene camera's linear units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Radiometry {
    /// Per-channel factor from the probe's linearized values to the camera's (colour balance and
    /// exposure ratio between the two cameras). Default `[1, 1, 1]`.
    #[serde(default = "Radiometry::unit")]
    pub scale: [f32; 3],
    /// 8-bit values at or above this are saturated: the true radiance is at least what they say.
    /// Default 255.
    #[serde(default = "Radiometry::full")]
    pub saturation_level: u8,
}

impl Radiometry {
    fn unit() -> [f32; 3] {
        [1.0; 3]
    }
    fn full() -> u8 {
        255
    }
}

impl Default for Radiometry {
    fn default() -> Self {
        Self {
            scale: Self::unit(),
            saturation_level: Self::full(),
        }
    }
}

/// A loaded probe calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeCalib {
    /// The lens.
    pub lens: Lens,
    /// Camera frame → scene frame.
    pub to_scene: DMat3,
    /// Radiometric calibration.
    pub radiometry: Radiometry,
    /// The probe camera's response: how its 8-bit codes linearize (sRGB when it has none).
    pub response: Option<response::ResponseCurve>,
}

/// Fill a lens description from the OpenCV file it names, if it names one, and build it.
///
/// # Errors
/// [`CalibError`] naming `origin` (the file the spec came from) or the OpenCV file.
pub fn resolve_lens(spec: &LensSpec, origin: &Path) -> Result<Lens, CalibError> {
    let mut spec = spec.clone();
    if let Some(file) = spec.opencv.take() {
        let path = origin.parent().unwrap_or(Path::new(".")).join(file);
        let cv = read_intrinsics(&path)?;
        if spec.fx != 0.0 || spec.fy != 0.0 || !spec.distortion.is_empty() {
            return Err(CalibError::BadValue {
                path: origin.to_path_buf(),
                key: "lens".into(),
                why: "give either `opencv = ...` or fx/fy/cx/cy/distortion, not both".into(),
            });
        }
        let k = cv.camera_matrix;
        spec.width = cv.width;
        spec.height = cv.height;
        // OpenCV puts pixel (i, j)'s centre at (i, j); relight at (i + ½, j + ½) (see
        // `crate::lens`): the same principal point is half a pixel further in relight's frame.
        (spec.fx, spec.cx, spec.fy, spec.cy) = (k[0], k[2] + 0.5, k[4], k[5] + 0.5);
        spec.distortion = cv.distortion;
        // OpenCV writes 5, 8, 12 or 14 radial-tangential terms; keep what our pinhole model
        // supports (8), and only when the rest (thin prism, tilt) are zero.
        if spec.model == LensKind::Pinhole && spec.distortion.len() > 8 {
            if spec.distortion[8..].iter().any(|&v| v != 0.0) {
                return Err(CalibError::BadValue {
                    path,
                    key: "distortion".into(),
                    why: "thin-prism/tilt terms (coefficients 9..14) are not supported".into(),
                });
            }
            spec.distortion.truncate(8);
        }
    }
    spec.build().map_err(|source| CalibError::Lens {
        path: origin.to_path_buf(),
        source,
    })
}

/// Load a probe calibration: our TOML, or an OpenCV file. An OpenCV file holds no lens model nor
/// orientation, so the probe is then taken to be a Kannala–Brandt fisheye (`cv2.fisheye`) with a
/// 180° field of view, looking straight up, image "up" towards scene +y; a warning says so. Anything
/// else needs our TOML with `opencv = "file"` in its `[lens]` (see `calib/demo-probe.toml`).
///
/// # Errors
/// [`CalibError`] naming the file and what is wrong.
pub fn load_probe(path: &Path) -> Result<ProbeCalib, CalibError> {
    let is_toml = path.extension().is_some_and(|e| e == "toml");
    if is_toml {
        let text =
            crate::bounds::read_text(path, crate::bounds::MAX_TEXT_FILE).map_err(|source| {
                CalibError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            })?;
        parse_probe(&text, path)
    } else {
        tracing::warn!(
            "probe calibration {} is a bare OpenCV file: taken as a Kannala-Brandt fisheye with a \
             180 deg field of view looking straight up (image up = scene +y); write a TOML with \
             `opencv = ...` in [lens] to say otherwise",
            path.display()
        );
        let file = ProbeCalibFile {
            lens: LensSpec::from_opencv(
                LensKind::KannalaBrandt,
                path.file_name().unwrap_or_default(),
            ),
            orientation: Orientation {
                optical_axis: [0.0, 0.0, 1.0],
                image_up: [0.0, 1.0, 0.0],
            },
            radiometry: Radiometry::default(),
            response: None,
        };
        build_probe(file, path)
    }
}

/// The embedded demo probe calibration (`calib/demo-probe.toml`).
pub const DEMO_PROBE: &str = include_str!("../../calib/demo-probe.toml");

/// Parse a probe calibration in our TOML format, as if read from `path`.
///
/// # Errors
/// [`CalibError`] naming `path` and what is wrong.
pub fn parse_probe(text: &str, path: &Path) -> Result<ProbeCalib, CalibError> {
    let file: ProbeCalibFile = toml::from_str(text).map_err(|e| CalibError::Parse {
        path: path.to_path_buf(),
        why: e.to_string(),
    })?;
    build_probe(file, path)
}

fn build_probe(file: ProbeCalibFile, path: &Path) -> Result<ProbeCalib, CalibError> {
    let lens = resolve_lens(&file.lens, path)?;
    let to_scene = file
        .orientation
        .camera_to_scene()
        .ok_or_else(|| CalibError::BadValue {
            path: path.to_path_buf(),
            key: "orientation".into(),
            why: "optical_axis and image_up must be non-zero and not parallel".into(),
        })?;
    if !file
        .radiometry
        .scale
        .iter()
        .all(|s| s.is_finite() && *s > 0.0)
    {
        return Err(CalibError::BadValue {
            path: path.to_path_buf(),
            key: "radiometry.scale".into(),
            why: format!(
                "must be positive and finite, got {:?}",
                file.radiometry.scale
            ),
        });
    }
    let response = file
        .response
        .map(|r| {
            let csv = path.parent().unwrap_or(Path::new(".")).join(&r.file);
            response::ResponseCurve::read_csv(&csv).map_err(|e| CalibError::BadValue {
                path: path.to_path_buf(),
                key: "response.file".into(),
                why: e.to_string(),
            })
        })
        .transpose()?;
    Ok(ProbeCalib {
        lens,
        to_scene,
        radiometry: file.radiometry,
        response,
    })
}
