//! Reading OpenCV's calibration output (`cv::FileStorage`, YAML or JSON).
//!
//! OpenCV writes matrices as `!!opencv-matrix` mappings (YAML) or `{"type_id": "opencv-matrix"}`
//! objects (JSON), both with `rows`, `cols`, `dt` and a row-major `data` list. The YAML files start
//! with `%YAML:1.0`, which is not valid YAML 1.2; that line is skipped before parsing.
//!
//! Recognised keys (the names used by OpenCV's samples and common scripts):
//! - camera matrix: `camera_matrix`, `cameraMatrix`, `K`, `M`, `intrinsics`;
//! - distortion: `distortion_coefficients`, `dist_coeffs`, `distCoeffs`, `D`, `dist`;
//! - size: `image_width` + `image_height`, or `image_size` / `imageSize` as `[w, h]`.

use super::CalibError;
use std::collections::BTreeMap;
use std::path::Path;

/// A value in a FileStorage file, reduced to what calibration needs.
#[derive(Debug, Clone, PartialEq)]
pub enum FsValue {
    /// A number.
    Number(f64),
    /// A matrix or a plain list of numbers, row-major.
    Matrix {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Row-major data.
        data: Vec<f64>,
    },
    /// Anything else (strings, nested maps): kept so unknown keys do not fail.
    Other,
}

/// The intrinsics found in an OpenCV file.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenCvIntrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// `[fx, 0, cx; 0, fy, cy; 0, 0, 1]`, row-major.
    pub camera_matrix: [f64; 9],
    /// Distortion coefficients in OpenCV's order.
    pub distortion: Vec<f64>,
}

const K_KEYS: &[&str] = &["camera_matrix", "cameraMatrix", "K", "M", "intrinsics"];
const D_KEYS: &[&str] = &[
    "distortion_coefficients",
    "dist_coeffs",
    "distCoeffs",
    "D",
    "dist",
];

/// Read the top-level keys of a FileStorage file (`.yml`, `.yaml` or `.json`).
///
/// # Errors
/// [`CalibError`] naming the file when it cannot be read or parsed.
pub fn read_file_storage(path: &Path) -> Result<BTreeMap<String, FsValue>, CalibError> {
    let text = crate::bounds::read_text(path, crate::bounds::MAX_TEXT_FILE).map_err(|source| {
        CalibError::Io {
            path: path.to_path_buf(),
            source,
        }
    })?;
    let is_json = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        || text.trim_start().starts_with('{');
    if is_json {
        parse_json(&text).map_err(|why| CalibError::Parse {
            path: path.to_path_buf(),
            why,
        })
    } else {
        parse_yaml(&text).map_err(|why| CalibError::Parse {
            path: path.to_path_buf(),
            why,
        })
    }
}

/// Read camera matrix, distortion and image size from an OpenCV calibration file.
///
/// # Errors
/// [`CalibError`] naming the file and the key that is missing or malformed.
pub fn read_intrinsics(path: &Path) -> Result<OpenCvIntrinsics, CalibError> {
    let map = read_file_storage(path)?;
    let missing = |what: &str, keys: &[&str]| CalibError::MissingKey {
        path: path.to_path_buf(),
        what: what.to_string(),
        tried: keys.join(", "),
    };
    let find = |keys: &[&str]| keys.iter().find_map(|k| map.get(*k));
    let k = match find(K_KEYS) {
        Some(FsValue::Matrix { rows, cols, data }) if rows * cols == 9 && data.len() == 9 => {
            let mut m = [0.0; 9];
            m.copy_from_slice(data);
            m
        }
        Some(_) => {
            return Err(CalibError::BadValue {
                path: path.to_path_buf(),
                key: "camera matrix".into(),
                why: "expected a 3x3 matrix".into(),
            });
        }
        None => return Err(missing("camera matrix", K_KEYS)),
    };
    // K = [fx, s, cx; 0, fy, cy; 0, 0, 1]. relight's lenses have no skew: refuse one rather than
    // drop it (cv2.fisheye.calibrate fits it unless CALIB_FIX_SKEW; 0.7–1.8 px at 30–80°).
    let bad_k = |why: String| CalibError::BadValue {
        path: path.to_path_buf(),
        key: "camera matrix".into(),
        why,
    };
    if k[1] != 0.0 {
        return Err(bad_k(format!(
            "skew K[0,1] = {} is not supported: calibrate with cv2.fisheye.CALIB_FIX_SKEW \
             (cv2.calibrateCamera fits no skew)",
            k[1]
        )));
    }
    if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err(bad_k(format!(
            "expected [fx, 0, cx; 0, fy, cy; 0, 0, 1], got row 2 = [{}, ..] and row 3 = [{}, {}, {}]",
            k[3], k[6], k[7], k[8]
        )));
    }
    let distortion = match find(D_KEYS) {
        Some(FsValue::Matrix { data, .. }) => data.clone(),
        Some(FsValue::Number(v)) => vec![*v],
        Some(FsValue::Other) => {
            return Err(CalibError::BadValue {
                path: path.to_path_buf(),
                key: "distortion".into(),
                why: "expected a list or matrix of numbers".into(),
            });
        }
        // A misnamed key must not read as a perfect lens.
        None => return Err(missing("distortion coefficients", D_KEYS)),
    };
    // OpenCV's own lengths: 4, 5, 8, 12 or 14 (radial-tangential; cv::initUndistortRectifyMap
    // rejects the others), 4 for its fisheye model. Which one applies is the lens model's call.
    if ![4, 5, 8, 12, 14].contains(&distortion.len()) {
        return Err(CalibError::BadValue {
            path: path.to_path_buf(),
            key: "distortion".into(),
            why: format!(
                "{} coefficients; OpenCV writes 4, 5, 8, 12 or 14",
                distortion.len()
            ),
        });
    }
    let as_u32 = |v: f64, key: &str| -> Result<u32, CalibError> {
        if v >= 1.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0 {
            Ok(v as u32)
        } else {
            Err(CalibError::BadValue {
                path: path.to_path_buf(),
                key: key.into(),
                why: format!("expected a positive whole number of pixels, got {v}"),
            })
        }
    };
    let (width, height) = match (map.get("image_width"), map.get("image_height")) {
        (Some(FsValue::Number(w)), Some(FsValue::Number(h))) => {
            (as_u32(*w, "image_width")?, as_u32(*h, "image_height")?)
        }
        _ => match ["image_size", "imageSize"].iter().find_map(|k| map.get(*k)) {
            Some(FsValue::Matrix { data, .. }) if data.len() == 2 => (
                as_u32(data[0], "image_size")?,
                as_u32(data[1], "image_size")?,
            ),
            _ => {
                return Err(missing(
                    "image size",
                    &["image_width + image_height", "image_size", "imageSize"],
                ));
            }
        },
    };
    Ok(OpenCvIntrinsics {
        width,
        height,
        camera_matrix: k,
        distortion,
    })
}

fn parse_json(text: &str) -> Result<BTreeMap<String, FsValue>, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let obj = v.as_object().ok_or("top level is not an object")?;
    Ok(obj
        .iter()
        .map(|(k, v)| (k.clone(), json_value(v)))
        .collect())
}

fn json_value(v: &serde_json::Value) -> FsValue {
    use serde_json::Value;
    let numbers = |list: &Vec<Value>| list.iter().map(Value::as_f64).collect::<Option<Vec<_>>>();
    match v {
        Value::Number(n) => n.as_f64().map_or(FsValue::Other, FsValue::Number),
        Value::Array(list) => numbers(list).map_or(FsValue::Other, |data| FsValue::Matrix {
            rows: data.len(),
            cols: 1,
            data,
        }),
        Value::Object(o) => {
            let rows = o.get("rows").and_then(Value::as_u64);
            let cols = o.get("cols").and_then(Value::as_u64);
            let data = o.get("data").and_then(Value::as_array).and_then(numbers);
            match (rows, cols, data) {
                (Some(rows), Some(cols), Some(data)) => FsValue::Matrix {
                    rows: rows as usize,
                    cols: cols as usize,
                    data,
                },
                _ => FsValue::Other,
            }
        }
        _ => FsValue::Other,
    }
}

fn parse_yaml(text: &str) -> Result<BTreeMap<String, FsValue>, String> {
    use yaml_rust2::{Yaml, YamlLoader};
    // OpenCV's "%YAML:1.0" directive is not valid YAML 1.2; its "!!opencv-matrix" tags are ignored.
    let body: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("%YAML"))
        .map(|l| l.replace("!!opencv-matrix", ""))
        .collect::<Vec<_>>()
        .join("\n");
    let docs = YamlLoader::load_from_str(&body).map_err(|e| e.to_string())?;
    let doc = docs
        .into_iter()
        .next()
        .ok_or("the file holds no YAML document")?;
    let Yaml::Hash(h) = doc else {
        return Err("top level is not a mapping".into());
    };
    fn number(y: &Yaml) -> Option<f64> {
        match y {
            Yaml::Real(s) => s.parse().ok(),
            Yaml::Integer(i) => Some(*i as f64),
            _ => None,
        }
    }
    fn value(y: &Yaml) -> FsValue {
        match y {
            Yaml::Real(_) | Yaml::Integer(_) => number(y).map_or(FsValue::Other, FsValue::Number),
            Yaml::Array(a) => {
                a.iter()
                    .map(number)
                    .collect::<Option<Vec<_>>>()
                    .map_or(FsValue::Other, |data| FsValue::Matrix {
                        rows: data.len(),
                        cols: 1,
                        data,
                    })
            }
            Yaml::Hash(m) => {
                let get = |k: &str| m.get(&Yaml::String(k.into()));
                let rows = get("rows").and_then(number);
                let cols = get("cols").and_then(number);
                let data = get("data").and_then(|d| match d {
                    Yaml::Array(a) => a.iter().map(number).collect::<Option<Vec<_>>>(),
                    _ => None,
                });
                match (rows, cols, data) {
                    (Some(r), Some(c), Some(data)) => FsValue::Matrix {
                        rows: r as usize,
                        cols: c as usize,
                        data,
                    },
                    _ => FsValue::Other,
                }
            }
            _ => FsValue::Other,
        }
    }
    Ok(h.iter()
        .filter_map(|(k, v)| k.as_str().map(|k| (k.to_string(), value(v))))
        .collect())
}
