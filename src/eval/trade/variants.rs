//! The bundles `relight bench trade` measures: the base pipeline with other domes and bake
//! settings, and where the `cut-regions` bundle keeps its fine level.

use super::{LightModel, PRUNED_CELLS};
use crate::bake::FineRegion;
use crate::config::Pipeline;
use crate::dome::Dome;
use crate::env::ProceduralSky;
use std::path::Path;

/// Shadow-ray strata for a uniform dome of `cells`: the ray density of the base pipeline's dome at
/// least, and never fewer than 2 × 2 per cell (1 × 1 leaves visible noise in fine cells).
pub fn strata_for(base_strata: u32, base_cells: u32, cells: u32) -> u32 {
    let s = f64::from(base_strata) * (f64::from(base_cells) / f64::from(cells)).sqrt();
    (s.round() as u32).max(2)
}

/// The base pipeline with another dome and bake settings.
pub fn variant(
    text: &str,
    path: &Path,
    cells: u32,
    strata: u32,
    fine_split: Option<u32>,
) -> Result<Pipeline, crate::config::ConfigError> {
    let mut p = Pipeline::from_str(text, path)?;
    p.file.dome.cells = cells;
    p.dome = Dome::new(p.file.dome).map_err(|source| crate::config::ConfigError::Dome {
        path: path.to_path_buf(),
        source,
    })?;
    // Penumbra strata keep their ratio to the strata (the base's 8 over 4 is 4 over 2 on the
    // fine cells), and stay above them.
    let base = p.file.bake.strata.max(1);
    p.file.bake.penumbra_strata = p.file.bake.penumbra_strata.map(|q| {
        ((f64::from(q) * f64::from(strata) / f64::from(base)).round() as u32).max(strata + 1)
    });
    p.file.bake.strata = strata;
    p.file.bake.fine_split = fine_split;
    Ok(p)
}

/// The uniform domes `methods` need, by cells, each once (the pruned methods' on
/// [`PRUNED_CELLS`]).
pub fn uniform_cells(methods: &[LightModel]) -> Vec<u32> {
    let mut cells: Vec<u32> = methods
        .iter()
        .filter_map(|m| match m {
            LightModel::Uniform(n) => Some(*n),
            LightModel::Threshold(_) | LightModel::ErrorBudget(_) | LightModel::Ambient(_) => {
                Some(PRUNED_CELLS)
            }
            _ => None,
        })
        .collect();
    cells.sort_unstable();
    cells.dedup();
    cells
}

/// Where the `cut-regions` bundle keeps its fine level: the band a sun crosses over a year at
/// latitude 48° (north at −y, so the bench's sun at azimuth 60° is on it), and 4° around each lamp
/// of the `room` sky.
pub fn bench_regions() -> Vec<FineRegion> {
    let mut r = vec![FineRegion::SunPath {
        latitude_deg: 48.0,
        north_azimuth_deg: 270.0,
        declination_deg: [-23.44, 23.44],
    }];
    for lamp in ProceduralSky::room(0.0).lamps {
        r.push(FineRegion::Toward {
            direction: lamp.direction.to_array(),
            within_deg: 4.0,
        });
    }
    r
}
