//! Temporal reuse: when only some weights changed since the last blend, update the blend by the
//! changed cells only, `I += Σ_{changed} Δr_i T_i`, instead of blending every cell again.
//!
//! Two errors are bounded:
//! - **skipped changes**: with `r̂` the weights the blend represents, `r` the current ones (zero
//!   outside the kept cells) and `E_i` the cells' energy ([`crate::prune::cell_energy`]), the cells are
//!   ranked by `c_i = lum|r̂_i − r_i| E_i` and the smallest are left stale while
//!   `Σ_stale c_i ≤ max_error · Σ_i lum(r_i) E_i`, the same measure as pruning's dropped energy
//!   fraction; every other changed cell is blended by its change. By the triangle inequality the
//!   blend's error against the full weights is then at most pruning's fraction plus `max_error`.
//!   A skipped change is not forgotten: it stays in `r̂ − r` and is ranked again next update, so
//!   slow drifts are caught up as soon as they matter;
//! - **drift**: incremental f32 additions round differently from a fresh blend; a full refresh every
//!   `refresh_every` updates (and whenever more than half the kept cells changed, when a full blend
//!   costs no more) resets it. `tests/temporal.rs` runs 10⁵ updates and checks the bound.

use super::BlendSums;
use super::tiled::{blend_add, blend_into};
use crate::bundle::Bundle;
use crate::prune::luminance;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// How a [`TemporalBlend`] decides; `[run] temporal = { max-error = 0.005, refresh-every = 256 }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct TemporalSettings {
    /// The stale fraction ([`TemporalBlend::stale_fraction`]) an update may leave: the smallest
    /// changes are skipped while their sum stays within it.
    pub max_error: f64,
    /// A full blend at least every this many updates.
    pub refresh_every: u32,
}

impl Default for TemporalSettings {
    fn default() -> Self {
        Self {
            max_error: 5e-3,
            refresh_every: 256,
        }
    }
}

impl TemporalSettings {
    /// Whether the settings are usable: a finite `max_error` in `[0, 1)` (0 updates every cell that
    /// moved at all) and a full blend at least every `refresh_every ≥ 1` updates.
    ///
    /// # Errors
    /// A message naming the value at fault and the range expected.
    pub fn check(&self) -> Result<(), String> {
        if !(self.max_error.is_finite() && (0.0..1.0).contains(&self.max_error)) {
            return Err(format!(
                "[run] temporal max-error = {}: expected a fraction of the blend's energy within \
                 0 <= e < 1 (0.005 is the default)",
                self.max_error
            ));
        }
        if self.refresh_every == 0 {
            return Err(
                "[run] temporal refresh-every = 0: expected at least 1 update between full blends \
                 (256 is the default)"
                    .into(),
            );
        }
        Ok(())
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

    /// The error the skipped changes leave, in the unit of pruning's dropped energy fraction:
    /// `Σ_i lum|r̂_i − r_i| E_i / Σ_i lum(r_i) E_i`, where `r̂` is what the blend represents, `r` the
    /// weights of the last [`update`](Self::update) restricted to `kept`, and `E` the cells' energy.
    /// At most `max_error` after every update.
    pub fn stale_fraction(&self, r: &[Vec3], kept: &[u32], energy: &[f64]) -> f64 {
        let total: f64 = r
            .iter()
            .zip(energy)
            .map(|(v, e)| f64::from(luminance(*v)) * e)
            .sum();
        if total <= 0.0 || self.represented.len() != r.len() {
            return 0.0;
        }
        let mut target = vec![Vec3::ZERO; r.len()];
        for &i in kept {
            target[i as usize] = r[i as usize];
        }
        let stale: f64 = (0..r.len())
            .map(|i| f64::from(luminance((self.represented[i] - target[i]).abs())) * energy[i])
            .sum();
        stale / total
    }

    /// Bring the blend to weights `r` restricted to `kept` (other cells weigh 0), leaving stale the
    /// smallest changes within `max_error` (see the module doc); `energy` is one
    /// [`crate::prune::cell_energy`] per cell.
    ///
    /// # Panics
    /// If `r.len()` or `energy.len()` differs from the bundle's cell count.
    pub fn update(
        &mut self,
        bundle: &Bundle,
        r: &[Vec3],
        kept: &[u32],
        energy: &[f64],
    ) -> TemporalUpdate {
        let n = r.len();
        assert_eq!(energy.len(), n, "one energy per cell");
        let target = |i: usize, keep: &[bool]| if keep[i] { r[i] } else { Vec3::ZERO };
        let mut keep = vec![false; n];
        for &i in kept {
            keep[i as usize] = true;
        }
        self.changed.clear();
        self.delta.clear();
        self.delta.resize(n, Vec3::ZERO);
        if self.started {
            let total: f64 = (0..n).map(|i| f64::from(luminance(r[i])) * energy[i]).sum();
            // (contribution, cell) of every cell that moved, smallest first.
            let mut moved: Vec<(f64, u32)> = (0..n)
                .filter(|&i| target(i, &keep) != self.represented[i])
                .map(|i| {
                    let d = (target(i, &keep) - self.represented[i]).abs();
                    (f64::from(luminance(d)) * energy[i], i as u32)
                })
                .collect();
            moved.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let budget = self.settings.max_error * total;
            let mut stale = 0.0;
            for &(c, i) in &moved {
                if stale + c <= budget {
                    stale += c;
                } else {
                    self.changed.push(i);
                    self.delta[i as usize] =
                        target(i as usize, &keep) - self.represented[i as usize];
                }
            }
            self.changed.sort_unstable();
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
