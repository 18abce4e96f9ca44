//! Temporal filtering of the light (`[run] light_filter`): a probe's sensor noise moves every
//! weight at every lighting update, and through the ratio composite every shadow's depth; the
//! filter averages each cell's radiance over the updates since its light last changed, and lets a
//! real change through at once.
//!
//! **The rule**, per cell `i`, on each update's radiance `x_i` (its luminance `y_i`):
//!
//! ```text
//! noise     σ_i² ← running mean of (y_i − y_i,prev)²/2   (consecutive raw samples; static light)
//! residual  e_i = y_i − lum(m_i),   its spread s_i = σ_i·√(1 + 1/n_i)
//! change    |e_i| > T·s_i  (this cell), or |Σ_i e_i/s_i| > T·√N  (all N cells at once: a step
//!           of the whole sky too small to show in any one cell)
//! update    on a change: m_i = x_i, n_i = 1;  else n_i = min(n_i + 1, W), m_i += (x_i − m_i)/n_i
//! ```
//!
//! Two parameters: the window `W` (8 by default: the mean runs over the first `W` updates of a
//! steady stretch, then on as an exponential average of weight `1/W`, whose variance is
//! `1/(2W − 1)` of one sample's: the noise's σ ÷ 3.9 at `W = 8`) and the threshold `T` (in standard deviations of the residual; 4 by default: a false
//! change in 16 000 per cell under Gaussian noise, and then one update is merely unfiltered). A
//! change is never smoothed, so a step passes in one update with no overshoot; a drift below the
//! threshold lags by about `W − 1` updates' worth of it, until the lag itself crosses the
//! threshold. `W = 1` turns the filter off (the output is the input). Noise-free light (σ = 0)
//! passes unchanged: every difference is a change. A change does not feed the noise estimate.
//!
//! The state lives in the stage that makes lighting updates, not in the probe source, so a source
//! that reconnects keeps it.

use crate::color::luminance;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// `[run] light_filter = { window = 8, threshold = 4 }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightFilterSpec {
    /// Updates averaged at most, `W` (1: no filtering).
    #[serde(default = "default_window")]
    pub window: u32,
    /// Change threshold, `T`, in standard deviations of the residual.
    #[serde(default = "default_threshold")]
    pub threshold: f32,
}

fn default_window() -> u32 {
    8
}
fn default_threshold() -> f32 {
    4.0
}

impl Default for LightFilterSpec {
    fn default() -> Self {
        Self {
            window: default_window(),
            threshold: default_threshold(),
        }
    }
}

/// Largest window (a minute of a 10 Hz probe; beyond it a drift lags for too long).
pub const MAX_WINDOW: u32 = 600;

impl LightFilterSpec {
    /// No filtering (a window of one update).
    pub const OFF: Self = Self {
        window: 1,
        threshold: 4.0,
    };

    /// Whether it filters at all.
    pub fn is_on(&self) -> bool {
        self.window > 1
    }

    /// Why the settings are unusable, if they are.
    ///
    /// # Errors
    /// A message naming the field, its value and the range.
    pub fn check(&self) -> Result<(), String> {
        if !(1..=MAX_WINDOW).contains(&self.window) {
            return Err(format!(
                "[run] light_filter window must be in 1..={MAX_WINDOW} (1 turns the filter off), got {}",
                self.window
            ));
        }
        if !(self.threshold.is_finite() && self.threshold >= 1.0) {
            return Err(format!(
                "[run] light_filter threshold must be a number of standard deviations of at least 1, got {}",
                self.threshold
            ));
        }
        Ok(())
    }
}

/// Differences the noise estimate takes as they come before it trusts itself (until then a cell
/// is not filtered).
const WARMUP: u32 = 4;

/// After the warm-up the estimate is a running mean over about this many updates.
const NOISE_MEMORY: f32 = 32.0;

/// After the warm-up a difference counts at most `CLIP²` times the estimate (so a real step
/// inflates it by `(CLIP² − 1)/32`, not by `(T² − 1)/32`), and the clipped mean is divided by
/// `E[min(z², CLIP²)]` of a standard normal `z` so that it stays unbiased for Gaussian noise.
const CLIP: f32 = 2.0;
const CLIPPED_MEAN: f32 = 0.9206;

#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    mean: Vec3,
    /// Updates averaged in `mean`.
    n: u32,
    /// The previous raw luminance.
    previous: f32,
    /// `σ²` of one sample's luminance.
    variance: f32,
    /// Differences seen (up to [`WARMUP`]).
    samples: u32,
}

impl Cell {
    /// The residual's spread, `σ·√(1 + 1/n)`; `None` until the noise estimate is warm.
    fn spread(&self) -> Option<f32> {
        (self.samples >= WARMUP).then(|| (self.variance * (1.0 + 1.0 / self.n as f32)).sqrt())
    }

    /// Feed the noise estimate with the difference to the previous raw sample (every update,
    /// changes included: clipped after the warm-up).
    fn learn(&mut self, y: f32) {
        let d = y - self.previous;
        let half = 0.5 * d * d;
        if !half.is_finite() {
            return;
        }
        if self.samples < WARMUP {
            self.samples += 1;
            self.variance += (half - self.variance) / self.samples as f32;
        } else {
            let clipped = half.min(CLIP * CLIP * self.variance) / CLIPPED_MEAN;
            self.variance += (clipped - self.variance) / NOISE_MEMORY;
        }
    }
}

/// The filter's state ([module docs](self)).
#[derive(Debug, Clone)]
pub struct LightFilter {
    spec: LightFilterSpec,
    cells: Vec<Cell>,
    /// Updates filtered, and updates in which some cell changed (all cells at once counted once).
    updates: u64,
    changes: u64,
    global_changes: u64,
}

/// What the filter did so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LightFilterReport {
    /// Updates filtered.
    pub updates: u64,
    /// Cell changes let through (summed over cells).
    pub cell_changes: u64,
    /// Updates taken as a change of the whole sky.
    pub sky_changes: u64,
}

impl LightFilter {
    /// A filter with nothing seen yet.
    pub fn new(spec: LightFilterSpec) -> Self {
        Self {
            spec,
            cells: Vec::new(),
            updates: 0,
            changes: 0,
            global_changes: 0,
        }
    }

    /// Filter one update's radiance in place.
    pub fn apply(&mut self, radiance: &mut [Vec3]) {
        if !self.spec.is_on() {
            return;
        }
        self.updates += 1;
        if self.cells.len() != radiance.len() {
            // The first update (or another dome): nothing to average with.
            self.cells = radiance
                .iter()
                .map(|&x| Cell {
                    mean: x,
                    n: 1,
                    previous: luminance(x),
                    ..Cell::default()
                })
                .collect();
            return;
        }
        let t = self.spec.threshold;
        // The residuals, standardized, and whether the whole sky moved.
        let mut sum = 0.0f64;
        let mut counted = 0usize;
        for (c, x) in self.cells.iter().zip(radiance.iter()) {
            if let Some(s) = c.spread().filter(|&s| s > 0.0) {
                let e = (luminance(*x) - luminance(c.mean)) / s;
                if e.is_finite() {
                    sum += f64::from(e);
                    counted += 1;
                }
            }
        }
        let sky_changed = counted > 0 && sum.abs() > f64::from(t) * (counted as f64).sqrt();
        self.global_changes += u64::from(sky_changed);
        let window = self.spec.window;
        for (c, x) in self.cells.iter_mut().zip(radiance.iter_mut()) {
            let y = luminance(*x);
            let e = y - luminance(c.mean);
            // A cell whose estimate is not warm, or with a non-finite light, is not filtered.
            let steady = c.spread().is_some_and(|s| e.abs() <= t * s);
            if sky_changed || !steady {
                self.changes += u64::from(!sky_changed && c.samples >= WARMUP);
                c.mean = *x;
                c.n = 1;
            } else {
                c.n = (c.n + 1).min(window);
                c.mean += (*x - c.mean) / c.n as f32;
                *x = c.mean;
            }
            c.learn(y);
            c.previous = y;
        }
    }

    /// What it did so far.
    pub fn report(&self) -> LightFilterReport {
        LightFilterReport {
            updates: self.updates,
            cell_changes: self.changes,
            sky_changes: self.global_changes,
        }
    }
}
