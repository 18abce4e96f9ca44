//! The light probe: a fisheye frame → `n` light weights `r_i`, the solid-angle-weighted mean radiance
//! of the probe pixels whose viewing direction falls in cell `i`.
//!
//! ```text
//! r_i = scale ⊙ (Σ_{p ∈ cell i} ω_p L(p)) / (Σ_{p ∈ cell i} ω_p)
//! ```
//!
//! with `ω_p` the pixel's solid angle (from the lens model), `L(p)` the linearized pixel value
//! (an 8-bit code through the calibration's response curve, sRGB without one) and
//! `scale` the probe-to-camera radiometric calibration. The table from pixel to (cell, ω_p) is built
//! once per calibration ([`ProbeSampler::new`]); sampling a frame is one pass over its pixels. A pixel
//! on a cell border splits its solid angle between the cells by the fraction of its footprint in each
//! (on a 4 × 4 sub-pixel grid), so a sun a few pixels wide lands in the right cells.
//!
//! Extremes, each with a defined result:
//! - a **saturated** 8-bit pixel (any channel at or above the saturation level) is a lower bound: its
//!   value is used, and it is counted in the cell's `saturated` fraction so callers can tell;
//! - a **non-finite** (NaN, ±Inf) or negative value in a linear frame is not light: the pixel is left
//!   out and counted as `invalid`;
//! - an **unobserved** cell (no valid pixel: outside the image circle, or every pixel invalid) takes
//!   the mean of its observed neighbours, repeated outwards; if nothing at all is observed, every
//!   weight is 0.

pub mod filter;
mod frame;
pub mod radiometry;

pub use crate::color::srgb8_to_linear_table;
pub use frame::ProbeFrame;

use crate::calib::{ProbeCalib, Radiometry};
use crate::dome::Dome;
use glam::{DVec2, Vec3};

/// Sub-pixel grid (per side) on which a pixel's footprint is split between cells.
const SUBPIXELS: u32 = 4;

/// A probe frame that does not fit the calibration.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProbeError {
    /// Wrong image size.
    #[error("probe frame is {got_width}x{got_height} but its calibration is for {width}x{height}")]
    WrongSize {
        /// Calibrated width.
        width: u32,
        /// Calibrated height.
        height: u32,
        /// Frame width.
        got_width: u32,
        /// Frame height.
        got_height: u32,
    },
    /// The buffer is shorter than its size says.
    #[error("probe frame buffer has {got} values, a {width}x{height} RGB frame needs {expected}")]
    BadBuffer {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Values needed.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// The weights measured from one probe frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeWeights {
    /// `r_i`, linear RGB in the scene camera's units.
    pub radiance: Vec<Vec3>,
    /// Per cell, the solid-angle fraction of its observed pixels that were saturated.
    pub saturated: Vec<f32>,
    /// Per cell, whether it was filled from its neighbours (no valid pixel).
    pub filled: Vec<bool>,
    /// Pixels left out as non-finite or negative.
    pub invalid_pixels: u64,
}

impl ProbeWeights {
    /// Cells with any saturated pixel.
    pub fn saturated_cells(&self) -> usize {
        self.saturated.iter().filter(|s| **s > 0.0).count()
    }
}

/// Maps probe frames to weights for one calibration and dome.
#[derive(Debug, Clone)]
pub struct ProbeSampler {
    width: u32,
    height: u32,
    /// `(pixel index, cell, solid angle)`: one entry per pixel and cell its footprint falls in.
    entries: Vec<(u32, u32, f32)>,
    neighbours: Vec<Vec<u32>>,
    radiometry: Radiometry,
    /// 8-bit code → linear value, per channel: the calibration's response, or sRGB.
    linear: [[f32; 256]; 3],
}

impl ProbeSampler {
    /// Build the pixel → cell table for `calib` and `dome`.
    pub fn new(calib: &ProbeCalib, dome: &Dome) -> Self {
        let lens = &calib.lens;
        let mut entries = Vec::new();
        let k = f64::from(SUBPIXELS);
        let mut cells: Vec<(u32, u32)> = Vec::with_capacity(4);
        for y in 0..lens.height {
            for x in 0..lens.width {
                // Which cells the pixel's footprint falls in, on a sub-pixel grid: a pixel on a cell
                // border splits its solid angle between them.
                cells.clear();
                let mut seen = 0u32;
                for a in 0..SUBPIXELS {
                    for b in 0..SUBPIXELS {
                        let px = DVec2::new(
                            f64::from(x) + (f64::from(b) + 0.5) / k,
                            f64::from(y) + (f64::from(a) + 0.5) / k,
                        );
                        let Some(d) = lens.unproject(px) else {
                            continue;
                        };
                        seen += 1;
                        let Some(cell) = dome.cell_of_f64(calib.to_scene * d) else {
                            continue;
                        };
                        match cells.iter_mut().find(|(c, _)| *c == cell) {
                            Some((_, n)) => *n += 1,
                            None => cells.push((cell, 1)),
                        }
                    }
                }
                let w = lens.pixel_solid_angle(x, y);
                if w <= 0.0 || seen == 0 {
                    continue;
                }
                for &(cell, n) in &cells {
                    entries.push((
                        y * lens.width + x,
                        cell,
                        (w * f64::from(n) / f64::from(seen)) as f32,
                    ));
                }
            }
        }
        Self {
            width: lens.width,
            height: lens.height,
            entries,
            neighbours: dome.cells().iter().map(|c| c.neighbours.clone()).collect(),
            radiometry: calib.radiometry,
            linear: calib
                .response
                .as_ref()
                .map_or([srgb8_to_linear_table(); 3], |r| r.linear),
        }
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.neighbours.len()
    }

    /// Solid angle the probe observes of each cell (sum of its pixels' solid angles).
    pub fn observed_solid_angle(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.cells()];
        for &(_, c, w) in &self.entries {
            out[c as usize] += f64::from(w);
        }
        out
    }

    /// Measure the weights of one frame.
    ///
    /// # Errors
    /// [`ProbeError`] when the frame's size differs from the calibration's or its buffer is short.
    pub fn sample(&self, frame: &ProbeFrame<'_>) -> Result<ProbeWeights, ProbeError> {
        let _span = tracing::debug_span!("probe_sample").entered();
        frame.check(self.width, self.height)?;
        let n = self.cells();
        let mut sum = vec![[0.0f64; 3]; n];
        let mut weight = vec![0.0f64; n];
        let mut saturated = vec![0.0f64; n];
        let mut invalid = 0u64;
        let level = self.radiometry.saturation_level;
        for &(p, c, w) in &self.entries {
            let (value, sat) = match frame {
                ProbeFrame::Srgb8 { data, .. } => {
                    let px = &data[3 * p as usize..3 * p as usize + 3];
                    let v = [
                        self.linear[0][px[0] as usize],
                        self.linear[1][px[1] as usize],
                        self.linear[2][px[2] as usize],
                    ];
                    (v, px.iter().any(|&b| b >= level))
                }
                ProbeFrame::Linear { data, .. } => {
                    let px = &data[3 * p as usize..3 * p as usize + 3];
                    if !px.iter().all(|v| v.is_finite() && *v >= 0.0) {
                        invalid += 1;
                        continue;
                    }
                    ([px[0], px[1], px[2]], false)
                }
            };
            let (c, w) = (c as usize, f64::from(w));
            for k in 0..3 {
                sum[c][k] += w * f64::from(value[k]);
            }
            weight[c] += w;
            if sat {
                saturated[c] += w;
            }
        }
        let s = self.radiometry.scale;
        let mut radiance: Vec<Option<Vec3>> = (0..n)
            .map(|c| {
                (weight[c] > 0.0).then(|| {
                    Vec3::new(
                        (sum[c][0] / weight[c]) as f32 * s[0],
                        (sum[c][1] / weight[c]) as f32 * s[1],
                        (sum[c][2] / weight[c]) as f32 * s[2],
                    )
                })
            })
            .collect();
        let filled: Vec<bool> = radiance.iter().map(Option::is_none).collect();
        self.fill_unobserved(&mut radiance);
        Ok(ProbeWeights {
            radiance: radiance
                .into_iter()
                .map(|r| r.unwrap_or(Vec3::ZERO))
                .collect(),
            saturated: saturated
                .iter()
                .zip(&weight)
                .map(|(s, w)| if *w > 0.0 { (s / w) as f32 } else { 0.0 })
                .collect(),
            filled,
            invalid_pixels: invalid,
        })
    }

    /// Give each unobserved cell the mean of its known neighbours, in waves outwards from the
    /// observed cells, until nothing changes. Cells that no wave reaches stay `None` (→ 0).
    fn fill_unobserved(&self, r: &mut [Option<Vec3>]) {
        loop {
            let mut next: Vec<(usize, Vec3)> = Vec::new();
            for (i, v) in r.iter().enumerate() {
                if v.is_some() {
                    continue;
                }
                let known: Vec<Vec3> = self.neighbours[i]
                    .iter()
                    .filter_map(|&j| r[j as usize])
                    .collect();
                if !known.is_empty() {
                    next.push((i, known.iter().copied().sum::<Vec3>() / known.len() as f32));
                }
            }
            if next.is_empty() {
                return;
            }
            for (i, v) in next {
                r[i] = Some(v);
            }
        }
    }
}
