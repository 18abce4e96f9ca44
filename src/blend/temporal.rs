//! Temporal reuse: when only some weights changed since the last blend, update the blend by the
//! changed cells only, `I += Σ_{changed} Δr_i T_i`, instead of blending every cell again.
//!
//! Two errors are bounded:
//! - **skipped changes**: a cell is updated when its weight moved by more than `threshold` of the
//!   brightest weight (luminance); otherwise the blend keeps its previous weight, so every represented
//!   weight is within `threshold · max lum(r)` of the current one;
//! - **drift**: incremental f32 additions round differently from a fresh blend; a full refresh every
//!   `refresh_every` updates (and whenever more than half the cells changed, when a full blend costs
//!   no more) resets it. `tests/temporal.rs` runs 10⁵ updates and checks the bound.

use super::BlendSums;
use super::tiled::{blend_add, blend_into};
use crate::bundle::Bundle;
use crate::prune::luminance;
use glam::Vec3;

/// How a [`TemporalBlend`] decides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemporalSettings {
    /// A cell is updated when `|lum(r_i − r_i,prev)| > threshold · max_j lum(r_j)`.
    pub threshold: f32,
    /// A full blend at least every this many updates.
    pub refresh_every: u32,
}

impl Default for TemporalSettings {
    fn default() -> Self {
        Self {
            threshold: 1e-3,
            refresh_every: 256,
        }
    }
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemporalUpdate {
    /// Cells blended (all kept cells on a full refresh).
    pub cells: usize,
    /// Whether it was a full blend.
    pub full: bool,
    /// Plane bytes read.
    pub bytes: u64,
}

/// A blend kept up to date incrementally.
#[derive(Debug, Clone, Default)]
pub struct TemporalBlend {
    settings: TemporalSettings,
    /// The weight each cell has in `sums` (zero for cells not kept).
    represented: Vec<Vec3>,
    sums: BlendSums,
    since_refresh: u32,
    started: bool,
    changed: Vec<u32>,
    delta: Vec<Vec3>,
}

impl TemporalBlend {
    /// A blend that will update incrementally with `settings`.
    pub fn new(settings: TemporalSettings) -> Self {
        Self {
            settings,
            ..Default::default()
        }
    }

    /// The current blend.
    pub fn sums(&self) -> &BlendSums {
        &self.sums
    }

    /// The weights the blend represents.
    pub fn represented(&self) -> &[Vec3] {
        &self.represented
    }

    /// Bring the blend to weights `r` restricted to `kept` (other cells weigh 0).
    ///
    /// # Panics
    /// If `r.len()` differs from the bundle's cell count.
    pub fn update(&mut self, bundle: &Bundle, r: &[Vec3], kept: &[u32]) -> TemporalUpdate {
        let n = r.len();
        let target = |i: usize, keep: &[bool]| if keep[i] { r[i] } else { Vec3::ZERO };
        let mut keep = vec![false; n];
        for &i in kept {
            keep[i as usize] = true;
        }
        let max = r.iter().map(|v| luminance(*v)).fold(0.0f32, f32::max);
        let limit = self.settings.threshold * max;
        self.changed.clear();
        self.delta.clear();
        self.delta.resize(n, Vec3::ZERO);
        if self.started {
            for i in 0..n {
                let d = target(i, &keep) - self.represented[i];
                if luminance(d.abs()) > limit || (d != Vec3::ZERO && target(i, &keep) == Vec3::ZERO)
                {
                    self.changed.push(i as u32);
                    self.delta[i] = d;
                }
            }
        }
        let full = !self.started
            || self.since_refresh + 1 >= self.settings.refresh_every
            || 2 * self.changed.len() > kept.len().max(1);
        if full {
            let bytes = blend_into(bundle, r, kept, &mut self.sums);
            self.represented = (0..n).map(|i| target(i, &keep)).collect();
            self.since_refresh = 0;
            self.started = true;
            return TemporalUpdate {
                cells: kept.len(),
                full: true,
                bytes,
            };
        }
        let bytes = if self.changed.is_empty() {
            0
        } else {
            blend_add(bundle, &self.delta, &self.changed, &mut self.sums)
        };
        for &i in &self.changed {
            self.represented[i as usize] = target(i as usize, &keep);
        }
        self.since_refresh += 1;
        TemporalUpdate {
            cells: self.changed.len(),
            full: false,
            bytes,
        }
    }
}
