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

/// Whether a `[run] cut` setting fits `bundle`: it needs a nested bundle, at least one frame, and an
/// error budget in `[0, 1]`. Returns the budget to use (the default when none is given).
///
/// # Errors
/// A message naming the value at fault and what was expected.
pub fn check_cut(bundle: &Bundle, cut: Option<CutBudget>) -> Result<CutBudget, String> {
    match (cut, bundle.nested()) {
        (Some(c), None) => Err(format!(
            "[run] cut = {c:?} needs a nested bundle, but {} has one level of {} cells: set \
             [bake] fine_split (see pipelines/demo-adaptive.toml) or remove cut",
            bundle.path().display(),
            bundle.dome().len()
        )),
        (Some(CutBudget::Frames(0)), _) => {
            Err("[run] cut = { frames = 0 }: expected at least 1 frame".into())
        }
        (Some(CutBudget::MaxError(e)), _) if !(0.0..=1.0).contains(&e) => Err(format!(
            "[run] cut = {{ max-error = {e} }}: expected a fraction within 0..=1"
        )),
        (c, _) => Ok(c.unwrap_or_default()),
    }
}

/// One line saying how `bundle` turns light into sources, for the start of a run.
pub fn describe(bundle: &Bundle, pruning: Pruning, budget: CutBudget) -> String {
    match bundle.nested() {
        Some(nd) => {
            let bounce = match (bundle.bounce_sources(), bundle.bounce_basis()) {
                (Some(r), Some(b)) => format!(
                    ", and {} bounce frames (a basis of the coarse cells' bounced light, residual \
                     {:.1} %)",
                    r.len(),
                    100.0 * b.residual
                ),
                (Some(r), None) => format!(", and {} bounce frames (one per coarse cell)", r.len()),
                _ => String::new(),
            };
            format!(
                "light: the cut of {} coarse + {} fine cells ({} refined), {budget:?} per update{bounce} \
                 ([run] pruning applies to flat bundles only)",
                nd.coarse().len(),
                nd.fine().len(),
                nd.refined_count()
            )
        }
        None => format!(
            "light: {} cells pruned by {pruning:?} per update",
            bundle.dome().len()
        ),
    }
}

/// The sources chosen for one update.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// One weight per source of the bundle.
    pub weights: Vec<Vec3>,
    /// What was kept and dropped; for a cut, `dropped_energy_fraction` is its estimated error.
    pub report: PruneReport,
    /// Frames the update blends: the kept cells of a flat bundle; for a cut, every coarse cell plus
    /// the kept fine cells (a coarse cell of zero weight still counts, as the cut's budget does),
    /// plus any bounce sources (outside the cut's budget).
    pub frames: usize,
}

/// Which sources each update blends, one rule per kind of bundle: a flat bundle's pruning, a
/// nested bundle's cut (with the per-fine-cell variation it ranks by).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LightModel<'a> {
    /// Prune a flat bundle's cells by this rule.
    Pruned(Pruning),
    /// Cut a nested bundle within `budget`; `variation` is [`crate::cut::fine_variation`].
    Cut {
        /// The cut's budget.
        budget: CutBudget,
        /// Per fine cell, for the cut's ranking.
        variation: &'a [f64],
    },
}

impl<'a> LightModel<'a> {
    /// The model `bundle` takes: pruned by `pruning` if flat, cut within `budget` if nested.
    pub fn for_bundle(
        bundle: &Bundle,
        pruning: Pruning,
        budget: CutBudget,
        variation: &'a [f64],
    ) -> Self {
        match bundle.nested() {
            None => LightModel::Pruned(pruning),
            Some(_) => LightModel::Cut { budget, variation },
        }
    }

    /// [`choose`] under this model. A nested bundle under [`LightModel::Pruned`] is cut within the
    /// default budget, without variation.
    pub fn choose(&self, bundle: &Bundle, energy: &[f64], r: &[Vec3]) -> Choice {
        match *self {
            LightModel::Pruned(p) => choose(bundle, energy, &[], p, CutBudget::default(), r),
            LightModel::Cut { budget, variation } => {
                choose(bundle, energy, variation, Pruning::None, budget, r)
            }
        }
    }
}

/// The dome a bundle's weights are sampled on: its fine level if it is nested.
pub fn sampling_dome(bundle: &Bundle) -> &Dome {
    bundle.nested().map_or(bundle.dome(), |nd| nd.fine())
}

/// Choose the sources for probe weights `r` (sampled on [`sampling_dome`]); `energy` is
/// [`crate::prune::cell_energy`] of the bundle and `variation` [`crate::cut::fine_variation`] (empty
/// for a flat bundle). A flat bundle is pruned by `pruning`, a nested one cut within `budget`.
///
/// # Panics
/// If `r` does not have one weight per cell of the sampling dome.
pub fn choose(
    bundle: &Bundle,
    energy: &[f64],
    variation: &[f64],
    pruning: Pruning,
    budget: CutBudget,
    r: &[Vec3],
) -> Choice {
    match bundle.nested() {
        None => {
            let report = pruning.apply(r, energy);
            Choice {
                weights: r.to_vec(),
                frames: report.kept.len(),
                report,
            }
        }
        Some(nd) => {
            // The cut ranks the cells' frames; the bounce sources (if any) follow them.
            let cells = nd.coarse().len() + nd.fine().len();
            let energy = &energy[..cells];
            let mut c = match budget {
                CutBudget::Frames(f) => cut(nd, r, energy, variation, f),
                CutBudget::MaxError(e) => cut_within_error(nd, r, energy, variation, e),
            };
            let frames = c.frames + bounce_weights(bundle, r, &mut c.weights, &mut c.kept);
            Choice {
                frames,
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

/// The exact blend of a bundle's finest level, as (weights, sources): every cell of a flat bundle;
/// for a nested one every fine cell at its own weight, each coarse cell without a fine level
/// (`fine_where`) at its children's mean on its own frame, and any bounce sources as
/// [`bounce_weights`] gives them. `r` is sampled on [`sampling_dome`].
///
/// # Panics
/// If `r` does not have one weight per cell of the sampling dome.
pub fn every_source(bundle: &Bundle, r: &[Vec3]) -> (Vec<Vec3>, Vec<u32>) {
    let Some(nd) = bundle.nested() else {
        return (r.to_vec(), (0..r.len() as u32).collect());
    };
    let nc = nd.coarse().len();
    assert_eq!(r.len(), nd.fine().len(), "one weight per fine cell");
    let mut w = vec![Vec3::ZERO; nc + nd.fine().len()];
    w[nc..].copy_from_slice(r);
    let mut kept: Vec<u32> = Vec::new();
    for c in 0..nc as u32 {
        let kids = nd.children(c);
        if nd.is_refined(c) {
            kept.extend(kids.iter().map(|&f| nc as u32 + f));
        } else {
            w[c as usize] = kids.iter().map(|&f| r[f as usize]).sum::<Vec3>() / kids.len() as f32;
            kept.push(c);
        }
    }
    bounce_weights(bundle, r, &mut w, &mut kept);
    kept.sort_unstable();
    (w, kept)
}

/// Give a nested bundle's bounce sources ([`Bundle::bounce_sources`]) their weights: coarse cell
/// `P`'s bounced light at its children's mean radiance `r̄_P = Σ_{f ∈ P} r_f / k²` — the whole
/// cell's light, whatever the cut kept of it as fine sources, since the bounced frames stand for
/// the cell as a whole; with a bounce basis ([`Bundle::bounce_basis`]) basis frame `j` at
/// `Σ_P U_Pj r̄_P`. `weights` (one per cell source: coarse, then fine) is extended to one per
/// source and `kept` gains the bounce sources. Returns how many were added (0 for a bundle
/// without them).
///
/// # Panics
/// If `r` does not have one weight per fine cell, or `weights` not one per cell source.
pub fn bounce_weights(
    bundle: &Bundle,
    r: &[Vec3],
    weights: &mut Vec<Vec3>,
    kept: &mut Vec<u32>,
) -> usize {
    let (Some(nd), Some(range)) = (bundle.nested(), bundle.bounce_sources()) else {
        return 0;
    };
    assert_eq!(r.len(), nd.fine().len(), "one weight per fine cell");
    assert_eq!(weights.len(), range.start, "one weight per cell source");
    let coarse: Vec<Vec3> = (0..nd.coarse().len() as u32)
        .map(|c| {
            let kids = nd.children(c);
            kids.iter().map(|&f| r[f as usize]).sum::<Vec3>() / kids.len() as f32
        })
        .collect();
    match bundle.bounce_basis() {
        // The basis frames' weights, mixed from the coarse cells' (`BounceBasis::mix`).
        Some(basis) => weights.extend(basis.mix(&coarse)),
        None => weights.extend(coarse),
    }
    kept.extend(range.clone().map(|s| s as u32));
    range.len()
}
