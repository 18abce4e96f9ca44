//! A camera's response curve from bracketed exposures of a still scene, and the merge of a
//! bracket into radiance (paper §2.1: the probe's HDR image from multiple exposures).
//!
//! **Recovery** (Debevec & Malik, "Recovering High Dynamic Range Radiance Maps from Photographs",
//! SIGGRAPH 1997; OpenCV's `CalibrateDebevec`). A pixel `i` of radiance `Eᵢ` exposed for `Δtⱼ`
//! records the code `zᵢⱼ = f(Eᵢ Δtⱼ)`; with `g = ln f⁻¹`, `g(zᵢⱼ) = ln Eᵢ + ln Δtⱼ`. Per channel,
//! `g` and every `ln Eᵢ` minimize
//!
//! ```text
//! Σᵢⱼ [w(zᵢⱼ) (g(zᵢⱼ) − ln Eᵢ − ln Δtⱼ)]² + λ Σ_z [w(z) g″(z)]²,   g(128) = 0,
//! ```
//!
//! with the hat weight `w(z) = min(z, 255 − z)` (codes near the ends carry the least
//! information, 0 and 255 none) and `g″(z) = g(z−1) − 2g(z) + g(z+1)`. Each `ln Eᵢ` is eliminated
//! in closed form (the weighted mean of its pixel's `g(z) − ln Δt`), which leaves 256 normal
//! equations in `g` alone, summed pixel by pixel: so every pixel of the bracket takes part where
//! OpenCV samples 70, and each code's value averages thousands of observations, the sensor's
//! quantization with them. The smoothness is what settles `g` where the data cannot: with every
//! exposure ratio a power of one number (±2 EV brackets are), a curve times any function periodic
//! in log exposure over that ratio fits the data exactly; Robertson's alternation (OpenCV's
//! `CalibrateRobertson`), which has no such term, settled 17 % off at some codes on a ±2 EV
//! bracket of a gamma camera. `λ` is relative to the data's mean weight per code, small enough
//! that a knee in the response stays a knee.
//!
//! **Merge** (`MergeDebevec`'s weights, averaged in linear light rather than in logarithms, so the
//! mean is of energy: a sun's disk keeps its energy): per pixel and channel
//! `E = Σⱼ w(zⱼ) f⁻¹(zⱼ)/Δtⱼ / Σⱼ w(zⱼ)`, the hat over codes 10–245 only ([`MERGE_CODES`]: a
//! curve is good to 1 % there, where the toe and the shoulder's knee and clip can be off by tens
//! of percent). Where every exposure is saturated the shortest one's
//! value is a lower bound; where every one is black, the longest one's.
//!
//! The curve is stored as `f⁻¹` itself (the linear exposure each code records, `f⁻¹(128) = 1`),
//! one row a code, in a CSV file the probe calibration names (`[response] file = "…"`).

use std::path::{Path, PathBuf};

/// Codes.
pub const CODES: usize = 256;

/// The code at which `g = 0` (`f⁻¹ = 1`).
pub const MID_CODE: usize = 128;

/// The smoothness `λ`, relative to the data's weight per code, by default.
pub const DEFAULT_LAMBDA: f64 = 0.01;

/// Errors of recovery, merging and the curve's file.
#[derive(Debug, thiserror::Error)]
pub enum ResponseError {
    /// Too few exposures, or frames of different sizes.
    #[error("{0}")]
    Input(String),
    /// The solve failed or gave a curve that is not one.
    #[error("the response could not be recovered: {0}")]
    Solve(String),
    /// The curve file cannot be read or is not a curve.
    #[error("{path}: {why}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
}

/// One exposure of a bracket: 8-bit RGB frames (`3·w·h` bytes) and its exposure time.
#[derive(Debug, Clone, Copy)]
pub struct Exposure<'a> {
    /// Interleaved RGB codes.
    pub rgb: &'a [u8],
    /// Exposure time, seconds (or any unit, the same for all).
    pub seconds: f64,
}

/// A camera's inverse response per channel: the linear exposure each code records.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseCurve {
    /// `linear[c][z] = f_c⁻¹(z)`, non-decreasing in `z`, `1` at [`MID_CODE`].
    pub linear: [[f32; CODES]; 3],
}

/// Debevec's hat weight.
pub fn weight(z: u8) -> f64 {
    f64::from(z.min(255 - z))
}

/// The codes a merge takes: those a recovered curve is good for (the toe below quantizes a
/// decade of exposure into a few codes, the shoulder above is a sensor's knee and clip).
pub const MERGE_CODES: std::ops::RangeInclusive<u8> = 10..=245;

/// The merge's weight: the hat within [`MERGE_CODES`], 0 outside.
pub fn merge_weight(z: u8) -> f64 {
    if MERGE_CODES.contains(&z) {
        weight(z)
    } else {
        0.0
    }
}

impl ResponseCurve {
    /// The sRGB transfer function as a response, scaled to 1 at [`MID_CODE`].
    pub fn srgb() -> Self {
        let t = crate::color::srgb8_to_linear_table();
        let mid = t[MID_CODE];
        let row: [f32; CODES] = std::array::from_fn(|z| t[z] / mid);
        Self { linear: [row; 3] }
    }

    /// Check the curve: finite, non-negative, non-decreasing.
    ///
    /// # Errors
    /// Which channel and code break it.
    pub fn check(&self) -> Result<(), String> {
        for (c, row) in self.linear.iter().enumerate() {
            for z in 0..CODES {
                if !(row[z].is_finite() && row[z] >= 0.0) {
                    return Err(format!(
                        "channel {c}, code {z}: {} is not a non-negative exposure",
                        row[z]
                    ));
                }
                if z > 0 && row[z] < row[z - 1] {
                    return Err(format!(
                        "channel {c}: code {z} records less light ({}) than code {} ({}): a \
                         response must not decrease",
                        row[z],
                        z - 1,
                        row[z - 1]
                    ));
                }
            }
        }
        Ok(())
    }

    /// Write the curve as CSV: a header, then `code,r,g,b` a line.
    ///
    /// # Errors
    /// The write's error, naming the file.
    pub fn write_csv(&self, path: &Path) -> Result<(), ResponseError> {
        let mut text = String::from("code,r,g,b\n");
        for z in 0..CODES {
            text += &format!(
                "{z},{},{},{}\n",
                self.linear[0][z], self.linear[1][z], self.linear[2][z]
            );
        }
        std::fs::write(path, text).map_err(|e| ResponseError::File {
            path: path.to_path_buf(),
            why: e.to_string(),
        })
    }

    /// Read a curve written by [`Self::write_csv`] (or any CSV of `code,r,g,b` rows for every
    /// code 0–255, a header line allowed).
    ///
    /// # Errors
    /// [`ResponseError::File`] naming the file, the line and what was expected.
    pub fn read_csv(path: &Path) -> Result<Self, ResponseError> {
        let bad = |why: String| ResponseError::File {
            path: path.to_path_buf(),
            why,
        };
        let text = crate::bounds::read_text(path, crate::bounds::MAX_TEXT_FILE)
            .map_err(|e| bad(e.to_string()))?;
        let mut linear = [[f32::NAN; CODES]; 3];
        let mut seen = [false; CODES];
        for (k, line) in text.lines().enumerate() {
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            if f.iter().all(|s| s.is_empty()) || (k == 0 && f[0].parse::<u32>().is_err()) {
                continue;
            }
            let row = || -> Option<(usize, [f32; 3])> {
                if f.len() != 4 {
                    return None;
                }
                let z: usize = f[0].parse().ok().filter(|z| *z < CODES)?;
                Some((
                    z,
                    [f[1].parse().ok()?, f[2].parse().ok()?, f[3].parse().ok()?],
                ))
            };
            let (z, v) = row().ok_or_else(|| {
                bad(format!(
                    "line {}: expected `code,r,g,b` with a code 0-255 and three numbers, got {line:?}",
                    k + 1
                ))
            })?;
            for c in 0..3 {
                linear[c][z] = v[c];
            }
            seen[z] = true;
        }
        if let Some(z) = seen.iter().position(|s| !s) {
            return Err(bad(format!(
                "no row for code {z}: expected one for each of 0-255"
            )));
        }
        let curve = Self { linear };
        curve.check().map_err(bad)?;
        Ok(curve)
    }
}

/// Whether every ratio between the exposure times `seconds` is a whole power of one number (±2 EV
/// brackets are: every ratio a power of 4), which leaves a recovered curve undetermined by a
/// function periodic in log exposure over that number (see the module's doc): a sentence for
/// the user if so, naming the number and a sequence that avoids it.
pub fn ambiguous_ratios(seconds: &[f64]) -> Option<String> {
    let mut t: Vec<f64> = seconds.iter().copied().filter(|s| *s > 0.0).collect();
    t.sort_by(f64::total_cmp);
    t.dedup();
    if t.len() < 2 {
        return None;
    }
    let steps: Vec<f64> = t.windows(2).map(|w| (w[1] / w[0]).ln()).collect();
    let base = steps.iter().copied().fold(f64::INFINITY, f64::min);
    let whole = steps.iter().all(|s| {
        let k = s / base;
        (k - k.round()).abs() < 0.02
    });
    whole.then(|| {
        format!(
            "every ratio between these exposure times is a power of {:.3}: the curve is then \
             settled only by its smoothness, and can be off by several percent; shutter stops \
             whose ratios differ (1/30, 1/100, 1/300, 1/1000 …: 3 and 10/3 in turn) determine it",
            base.exp()
        )
    })
}

/// How [`recover`] weighs smoothness and samples.
#[derive(Debug, Clone, Copy)]
pub struct RecoverSettings {
    /// Smoothness `λ`, relative to the mean weight the data put on one code.
    pub lambda: f64,
    /// Every `stride`-th pixel is used.
    pub stride: usize,
}

impl Default for RecoverSettings {
    fn default() -> Self {
        Self {
            lambda: DEFAULT_LAMBDA,
            stride: 1,
        }
    }
}

fn check_bracket(exposures: &[Exposure<'_>]) -> Result<usize, ResponseError> {
    if exposures.len() < 2 {
        return Err(ResponseError::Input(format!(
            "{} exposure(s): a response needs at least 2 of the same still scene",
            exposures.len()
        )));
    }
    let n = exposures[0].rgb.len();
    if n == 0 || !n.is_multiple_of(3) {
        return Err(ResponseError::Input(format!(
            "an exposure of {n} bytes is not RGB"
        )));
    }
    for (j, e) in exposures.iter().enumerate() {
        if e.rgb.len() != n {
            return Err(ResponseError::Input(format!(
                "exposure {j} has {} bytes, exposure 0 has {n}: the frames must be one size",
                e.rgb.len()
            )));
        }
        if !(e.seconds.is_finite() && e.seconds > 0.0) {
            return Err(ResponseError::Input(format!(
                "exposure {j}: {} s is not a positive exposure time",
                e.seconds
            )));
        }
    }
    Ok(n / 3)
}

/// Recover the response of the camera that took `exposures` (a still scene, one frame an
/// exposure time).
///
/// # Errors
/// [`ResponseError`]: fewer than two exposures, frames of different sizes, a channel with too
/// few informative pixels, a singular system, or a curve that decreases (a scene that moved, or
/// exposures mislabelled).
pub fn recover(
    exposures: &[Exposure<'_>],
    settings: RecoverSettings,
) -> Result<ResponseCurve, ResponseError> {
    let pixels = check_bracket(exposures)?;
    if settings.stride == 0 || !(settings.lambda.is_finite() && settings.lambda > 0.0) {
        return Err(ResponseError::Input(format!(
            "stride {} and lambda {}: expected a stride of at least 1 and a positive lambda",
            settings.stride, settings.lambda
        )));
    }
    let mut linear = [[0.0f32; CODES]; 3];
    for (c, row) in linear.iter_mut().enumerate() {
        let g = solve_channel(exposures, pixels, c, settings)?;
        *row = std::array::from_fn(|z| g[z].exp() as f32);
        // Quantization noise can bend the curve by a hair where codes are rare: keep it monotone.
        for z in 1..CODES {
            row[z] = row[z].max(row[z - 1]);
        }
    }
    let curve = ResponseCurve { linear };
    curve.check().map_err(ResponseError::Solve)?;
    Ok(curve)
}

/// Debevec–Malik's least squares for channel `c` with the radiances eliminated: the normal
/// equations in `g` alone, accumulated pixel by pixel, `g(128) = 0` by leaving it out.
fn solve_channel(
    exposures: &[Exposure<'_>],
    pixels: usize,
    c: usize,
    settings: RecoverSettings,
) -> Result<Vec<f64>, ResponseError> {
    let ln_t: Vec<f64> = exposures.iter().map(|e| e.seconds.ln()).collect();
    let mut a = nalgebra::DMatrix::<f64>::zeros(CODES, CODES);
    let mut r = nalgebra::DVector::<f64>::zeros(CODES);
    let mut data_weight = 0.0;
    let mut used = 0usize;
    let mut terms: Vec<(usize, f64, f64)> = Vec::with_capacity(exposures.len());
    for i in (0..pixels).step_by(settings.stride) {
        terms.clear();
        for (e, b) in exposures.iter().zip(&ln_t) {
            let z = e.rgb[3 * i + c];
            let w = weight(z);
            if w > 0.0 {
                terms.push((usize::from(z), w * w, *b));
            }
        }
        // One informative exposure ties only its own pixel's radiance: it says nothing of g.
        if terms.len() < 2 {
            continue;
        }
        used += 1;
        let s: f64 = terms.iter().map(|t| t.1).sum();
        let sb: f64 = terms.iter().map(|t| t.1 * t.2).sum();
        for &(z, wt, b) in &terms {
            a[(z, z)] += wt;
            r[z] += wt * b;
            data_weight += wt;
            // − (1/s) v vᵀ and − (1/s)(Σ a b) v, with v = Σ a_j e_{z_j}.
            r[z] -= wt * sb / s;
            for &(z2, wt2, _) in &terms {
                a[(z, z2)] -= wt * wt2 / s;
            }
        }
    }
    if used < 16 {
        return Err(ResponseError::Solve(format!(
            "channel {c}: {used} pixels between black and saturated in two exposures or more; a \
             bracket of a still scene with some mid-tones is needed"
        )));
    }
    // λ relative to the data: per code, the mean weight the data put on one code.
    let lambda = settings.lambda * data_weight / CODES as f64;
    for z in 1..CODES - 1 {
        let w2 = lambda * (weight(z as u8) / 127.0).powi(2);
        let d = [(z - 1, 1.0), (z, -2.0), (z + 1, 1.0)];
        for &(p, dp) in &d {
            for &(q, dq) in &d {
                a[(p, q)] += w2 * dp * dq;
            }
        }
    }
    // g(128) = 0: drop its row and column.
    let keep: Vec<usize> = (0..CODES).filter(|&z| z != MID_CODE).collect();
    let reduced = a.select_rows(&keep).select_columns(&keep);
    let rhs = r.select_rows(&keep);
    let x = reduced
        .lu()
        .solve(&rhs)
        .ok_or_else(|| ResponseError::Solve(format!("channel {c}: the system is singular")))?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err(ResponseError::Solve(format!("channel {c}: not finite")));
    }
    let mut g = vec![0.0; CODES];
    for (k, &z) in keep.iter().enumerate() {
        g[z] = x[k];
    }
    Ok(g)
}

/// Merge a bracket of one still scene into linear radiance (`3·w·h` floats into `out`), in the
/// units of `f⁻¹` per unit of exposure time; returns how many pixel channels were saturated in
/// every exposure (their value a lower bound). Where no exposure has a code in [`MERGE_CODES`],
/// the shortest one's value is taken (for a bright pixel) or the longest one's (a dark one).
///
/// # Errors
/// [`ResponseError::Input`] for fewer than one exposure or frames of different sizes.
pub fn merge(
    exposures: &[Exposure<'_>],
    curve: &ResponseCurve,
    out: &mut Vec<f32>,
) -> Result<u64, ResponseError> {
    if exposures.len() == 1 {
        let e = exposures[0];
        out.clear();
        out.extend(
            e.rgb
                .iter()
                .enumerate()
                .map(|(k, &z)| curve.linear[k % 3][usize::from(z)] / e.seconds as f32),
        );
        return Ok(e.rgb.iter().filter(|&&z| z == 255).count() as u64);
    }
    check_bracket(exposures)?;
    let shortest = exposures
        .iter()
        .min_by(|a, b| a.seconds.total_cmp(&b.seconds))
        .copied()
        .unwrap_or(exposures[0]);
    let longest = exposures
        .iter()
        .max_by(|a, b| a.seconds.total_cmp(&b.seconds))
        .copied()
        .unwrap_or(exposures[0]);
    let n = exposures[0].rgb.len();
    let inv: Vec<f64> = exposures.iter().map(|e| 1.0 / e.seconds).collect();
    out.clear();
    out.reserve(n);
    let mut saturated = 0u64;
    for k in 0..n {
        let c = k % 3;
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (e, inv) in exposures.iter().zip(&inv) {
            let z = e.rgb[k];
            let w = merge_weight(z);
            num += w * f64::from(curve.linear[c][usize::from(z)]) * inv;
            den += w;
        }
        let v = if den > 0.0 {
            num / den
        } else if shortest.rgb[k] >= 128 {
            saturated += u64::from(shortest.rgb[k] == 255);
            f64::from(curve.linear[c][usize::from(shortest.rgb[k])]) / shortest.seconds
        } else {
            f64::from(curve.linear[c][usize::from(longest.rgb[k])]) / longest.seconds
        };
        out.push(v as f32);
    }
    Ok(saturated)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curve_round_trips_through_its_file_and_bad_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("r.csv");
        let c = ResponseCurve::srgb();
        c.write_csv(&f).unwrap();
        assert_eq!(ResponseCurve::read_csv(&f).unwrap(), c);
        assert!((c.linear[1][MID_CODE] - 1.0).abs() < 1e-6);
        let text = std::fs::read_to_string(&f).unwrap();
        std::fs::write(&f, text.replace("\n200,", "\n200,x")).unwrap();
        let e = ResponseCurve::read_csv(&f).unwrap_err().to_string();
        assert!(e.contains("r.csv") && e.contains("line 202"), "{e}");
        let cut: String = text.lines().take(100).map(|l| format!("{l}\n")).collect();
        std::fs::write(&f, cut).unwrap();
        let e = ResponseCurve::read_csv(&f).unwrap_err().to_string();
        assert!(e.contains("no row for code 99"), "{e}");
    }

    #[test]
    fn brackets_of_one_ratio_are_told_apart_from_shutter_stops() {
        let ev2 = [1.0, 0.25, 0.0625, 1.0 / 64.0];
        assert!(ambiguous_ratios(&ev2).unwrap().contains("power of 4.000"));
        assert!(ambiguous_ratios(&[1.0, 0.25, 1.0 / 64.0]).is_some());
        assert!(ambiguous_ratios(&[1.0 / 30.0, 0.01, 1.0 / 300.0, 0.001]).is_none());
    }

    #[test]
    fn a_single_exposure_merges_to_its_curve_over_its_time() {
        let c = ResponseCurve::srgb();
        let rgb = [0u8, 128, 255];
        let mut out = Vec::new();
        let sat = merge(
            &[Exposure {
                rgb: &rgb,
                seconds: 0.5,
            }],
            &c,
            &mut out,
        )
        .unwrap();
        assert_eq!(out, vec![0.0, 2.0, c.linear[2][255] * 2.0]);
        assert_eq!(sat, 1);
    }
}

#[cfg(test)]
mod recovery {
    use super::*;

    /// A gamma-2.2 camera over a ramp of radiances, four exposures 4x apart, quantized with half
    /// a code of dither: the recovered curve is the gamma curve.
    #[test]
    fn a_gamma_camera_is_recovered() {
        let n: i32 = 3 * 4096;
        let radiance: Vec<f64> = (0..n).map(|k| 0.001 * 1.002f64.powi(k / 3)).collect();
        let times = [1.0, 0.25, 0.0625, 0.015625];
        let mut state = 1u64;
        let mut dither = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let frames: Vec<Vec<u8>> = times
            .iter()
            .map(|t| {
                radiance
                    .iter()
                    .map(|e| {
                        (255.0 * (e * t).min(1.0).powf(1.0 / 2.2) + dither())
                            .round()
                            .clamp(0.0, 255.0) as u8
                    })
                    .collect()
            })
            .collect();
        let e: Vec<Exposure<'_>> = frames
            .iter()
            .zip(times)
            .map(|(f, t)| Exposure { rgb: f, seconds: t })
            .collect();
        let c = recover(&e, RecoverSettings::default()).unwrap();
        for z in [20usize, 60, 100, 160, 200, 240] {
            let truth = (z as f64 / 128.0).powf(2.2);
            let got = f64::from(c.linear[0][z]);
            assert!((got / truth - 1.0).abs() < 0.02, "{z}: {got} vs {truth}");
        }
    }
}
