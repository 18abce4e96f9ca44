//! A bracket of exposures on disk, for `relight calib response`: the 8-bit frames of one still
//! scene in a directory (PNG or JPEG, natural order of names) and their exposure times, from the
//! command line or from the directory's `exposures.txt` (one `NAME SECONDS` a line, `SECONDS` a
//! number or a fraction such as `1/30`; `#` starts a comment).

use super::images::natural_order;
use crate::stream::SourceError;
use std::path::{Path, PathBuf};

/// The sidecar a bracket directory may hold.
pub const SIDECAR: &str = "exposures.txt";

/// One frame of a bracket.
#[derive(Debug, Clone)]
pub struct BracketFrame {
    /// Its file.
    pub path: PathBuf,
    /// Exposure time, seconds.
    pub seconds: f64,
    /// Width and height.
    pub size: (u32, u32),
    /// RGB codes.
    pub rgb: Vec<u8>,
}

/// `1/30`, `0.0333` or `2` as seconds.
pub fn parse_seconds(text: &str) -> Option<f64> {
    let t = text.trim();
    let v = match t.split_once('/') {
        Some((n, d)) => n.trim().parse::<f64>().ok()? / d.trim().parse::<f64>().ok()?,
        None => t.parse().ok()?,
    };
    (v.is_finite() && v > 0.0).then_some(v)
}

fn bad(path: &Path, why: String) -> SourceError {
    SourceError::Format {
        path: path.to_path_buf(),
        why,
    }
}

/// The frames in `dir` with their times: `times` in the frames' order if given, else the
/// sidecar's.
///
/// # Errors
/// [`SourceError`] naming the directory, the sidecar's line or the frame: fewer than two frames,
/// times that do not match the frames, frames of different sizes.
pub fn load_bracket(dir: &Path, times: Option<&[f64]>) -> Result<Vec<BracketFrame>, SourceError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| SourceError::Io {
            path: dir.to_path_buf(),
            source: e,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    ["png", "jpg", "jpeg"]
                        .iter()
                        .any(|x| e.eq_ignore_ascii_case(x))
                })
        })
        .collect();
    files.sort_by(|a, b| natural_order(&a.to_string_lossy(), &b.to_string_lossy()));
    if files.len() < 2 {
        return Err(bad(
            dir,
            format!(
                "{} PNG or JPEG frame(s): a bracket needs at least 2 exposures of one still scene",
                files.len()
            ),
        ));
    }
    let seconds: Vec<f64> = match times {
        Some(t) => {
            if t.len() != files.len() {
                return Err(bad(
                    dir,
                    format!(
                        "{} exposure times for {} frames: give one a frame, in the frames' order",
                        t.len(),
                        files.len()
                    ),
                ));
            }
            t.to_vec()
        }
        None => sidecar_times(dir, &files)?,
    };
    let mut out: Vec<BracketFrame> = Vec::with_capacity(files.len());
    for (path, seconds) in files.into_iter().zip(seconds) {
        let img = image::open(&path)
            .map_err(|e| bad(&path, e.to_string()))?
            .to_rgb8();
        let size = img.dimensions();
        if let Some(first) = out.first()
            && first.size != size
        {
            return Err(bad(
                &path,
                format!(
                    "it is {}x{}, but {} is {}x{}: a bracket is one view",
                    size.0,
                    size.1,
                    first.path.display(),
                    first.size.0,
                    first.size.1
                ),
            ));
        }
        out.push(BracketFrame {
            path,
            seconds,
            size,
            rgb: img.into_raw(),
        });
    }
    Ok(out)
}

/// The sidecar's time for each of `files`.
fn sidecar_times(dir: &Path, files: &[PathBuf]) -> Result<Vec<f64>, SourceError> {
    let path = dir.join(SIDECAR);
    let text = crate::bounds::read_text(&path, crate::bounds::MAX_TEXT_FILE).map_err(|e| {
        bad(
            &path,
            format!("{e}: give the exposure times with --times, or one `NAME SECONDS` a line here"),
        )
    })?;
    let mut named: Vec<(String, f64)> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(name), Some(t), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(bad(
                &path,
                format!("line {}: expected `NAME SECONDS`, got {line:?}", k + 1),
            ));
        };
        let t = parse_seconds(t).ok_or_else(|| {
            bad(
                &path,
                format!(
                    "line {}: {t:?} is not a positive time (seconds, or 1/30)",
                    k + 1
                ),
            )
        })?;
        named.push((name.to_string(), t));
    }
    files
        .iter()
        .map(|f| {
            let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
            named
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, t)| *t)
                .ok_or_else(|| bad(&path, format!("no exposure time for {name}")))
        })
        .collect()
}

/// A probe source whose frames cycle through the exposure times `times` (a bracket a cycle, the
/// first frame of the stream the first of a bracket), each complete bracket merged into one
/// linear frame through the probe's response ([`crate::calib::response::merge`]): paper §2.1's
/// HDR probe from multiple exposures, the sun from the shortest. Merged values are the curve's
/// linear units per second of exposure; the calibration's `[radiometry] scale` takes them to the
/// camera's.
pub struct BracketedProbe {
    inner: Box<dyn crate::stream::ProbeSource>,
    times: Vec<f64>,
    curve: crate::calib::response::ResponseCurve,
    frames: Vec<Vec<u8>>,
    frame: crate::stream::ProbeImage,
    seq: u64,
    saturated: u64,
    warnings: Vec<String>,
}

impl BracketedProbe {
    /// Merge `inner`'s frames in brackets of `times` through `curve`.
    ///
    /// # Errors
    /// [`SourceError::Format`] for fewer than two times or one that is not positive.
    pub fn new(
        inner: Box<dyn crate::stream::ProbeSource>,
        times: &[f64],
        curve: crate::calib::response::ResponseCurve,
    ) -> Result<Self, SourceError> {
        if times.len() < 2 || !times.iter().all(|t| t.is_finite() && *t > 0.0) {
            return Err(SourceError::Format {
                path: PathBuf::from(inner.describe()),
                why: format!(
                    "exposures = {times:?}: a bracket needs at least two positive exposure times \
                     (seconds)"
                ),
            });
        }
        let (w, h) = inner.size();
        Ok(Self {
            inner,
            times: times.to_vec(),
            curve,
            frames: vec![Vec::new(); times.len()],
            frame: crate::stream::ProbeImage::new(w, h),
            seq: 0,
            saturated: 0,
            warnings: Vec::new(),
        })
    }
}

impl crate::stream::ProbeSource for BracketedProbe {
    fn size(&self) -> (u32, u32) {
        self.inner.size()
    }

    fn next(&mut self, img: &mut crate::stream::ProbeImage) -> Result<bool, SourceError> {
        use crate::stream::ProbeData;
        for j in 0..self.times.len() {
            if !self.inner.next(&mut self.frame)? {
                if j > 0 {
                    self.warnings.push(format!(
                        "{}: the stream ended {j} frames into a bracket of {}; those frames are \
                         lost",
                        self.inner.describe(),
                        self.times.len()
                    ));
                }
                return Ok(false);
            }
            let ProbeData::Srgb8(bytes) = &self.frame.data else {
                return Err(SourceError::Format {
                    path: PathBuf::from(self.inner.describe()),
                    why: "a bracketed probe's frames must be 8-bit (PNG, JPEG, video), not \
                          linear"
                        .into(),
                });
            };
            self.frames[j].clone_from(bytes);
        }
        let exposures: Vec<crate::calib::response::Exposure<'_>> = self
            .frames
            .iter()
            .zip(&self.times)
            .map(|(f, t)| crate::calib::response::Exposure {
                rgb: f,
                seconds: *t,
            })
            .collect();
        let mut merged = match std::mem::replace(&mut img.data, ProbeData::Srgb8(Vec::new())) {
            ProbeData::Linear(v) => v,
            ProbeData::Srgb8(_) => Vec::new(),
        };
        self.saturated += crate::calib::response::merge(&exposures, &self.curve, &mut merged)
            .map_err(|e| SourceError::Format {
                path: PathBuf::from(self.inner.describe()),
                why: e.to_string(),
            })?;
        img.data = ProbeData::Linear(merged);
        img.seq = self.seq;
        img.timestamp_ns = self.frame.timestamp_ns;
        img.captured = self.frame.captured;
        self.seq += 1;
        Ok(true)
    }

    fn warnings(&self) -> Vec<String> {
        let mut w = self.inner.warnings();
        w.extend(self.warnings.iter().cloned());
        if self.saturated > 0 {
            w.push(format!(
                "{}: {} pixel channels saturated in every exposure of their bracket (the sun \
                 brighter than the shortest exposure holds?): their light is a lower bound",
                self.inner.describe(),
                self.saturated
            ));
        }
        w
    }

    fn describe(&self) -> String {
        format!(
            "{}, brackets of {} exposures ({:.3e} to {:.3e} s) merged through the response",
            self.inner.describe(),
            self.times.len(),
            self.times.iter().copied().fold(f64::INFINITY, f64::min),
            self.times.iter().copied().fold(0.0, f64::max)
        )
    }
}
