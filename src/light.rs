//! Which sources a lighting update blends, and with what weights: the light model of a bundle.
//!
//! - A flat bundle: the probe is sampled on its dome and [`Pruning`] picks the cells.
//! - A nested bundle (`[bake] fine_split`): the probe is sampled on the fine level and the
//!   [`cut`](crate::cut) keeps every coarse cell plus the fine cells that matter, under a
//!   [`CutBudget`] — 400 frames by default, the blend cost of a 400-cell dome with the shadows of
//!   6400 cells under a sun or lamps (`relight bench trade`).

use crate::bundle::Bundle;
use crate::cut::{cut, cut_within_error};
use crate::dome::Dome;
use crate::prune::{PruneReport, Pruning};
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// The budget of the cut of a nested bundle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum CutBudget {
    /// At most this many frames (coarse cells included).
    Frames(usize),
    /// The fewest frames whose estimated error is at most this fraction.
    MaxError(f64),
}

impl Default for CutBudget {
    fn default() -> Self {
        CutBudget::Frames(400)
    }
}

/// The sources chosen for one update.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// One weight per source of the bundle.
    pub weights: Vec<Vec3>,
    /// What was kept and dropped; for a cut, `dropped_energy_fraction` is its estimated error.
    pub report: PruneReport,
}

/// The dome a bundle's weights are sampled on: its fine level if it is nested.
pub fn sampling_dome(bundle: &Bundle) -> &Dome {
    bundle.nested().map_or(bundle.dome(), |nd| nd.fine())
}

/// Choose the sources for probe weights `r` (sampled on [`sampling_dome`]); `energy` is
/// [`crate::prune::cell_energy`] of the bundle. A flat bundle is pruned by `pruning`, a nested one
/// cut within `cut`.
///
/// # Panics
/// If `r` does not have one weight per cell of the sampling dome.
pub fn choose(
    bundle: &Bundle,
    energy: &[f64],
    pruning: Pruning,
    budget: CutBudget,
    r: &[Vec3],
) -> Choice {
    match bundle.nested() {
        None => Choice {
            weights: r.to_vec(),
            report: pruning.apply(r, energy),
        },
        Some(nd) => {
            let c = match budget {
                CutBudget::Frames(f) => cut(nd, r, energy, f),
                CutBudget::MaxError(e) => cut_within_error(nd, r, energy, e),
            };
            Choice {
                report: PruneReport {
                    dropped: bundle.sources() - c.kept.len(),
                    kept: c.kept,
                    dropped_energy_fraction: c.estimated_error,
                },
                weights: c.weights,
            }
        }
    }
}
