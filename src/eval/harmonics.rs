//! What `relight bench harmonics` measures: harmonic images, projected from a bundle's cell
//! frames or made by the simulated rig ([`crate::eval::rig`]), scored against the truth renderer
//! band by band.

use crate::harmonics::{CellHarmonics, harmonic_count};
use serde::Serialize;

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct HarmonicsRow {
    /// The object: `diffuse` (the demo's) or `glossy` (`pipelines/demo-glossy.toml`'s).
    pub object: String,
    /// The sky.
    pub sky: String,
    /// How the harmonic images were made: `cells` (projected from the bundle's cell frames),
    /// `point` or `els` (from the simulated rig's images under point lights or extended sources).
    pub source: String,
    /// Band (0: the cells themselves, no band limit).
    pub band: u32,
    /// Input images: the bundle's cell frames, or the rig's captures (4B²).
    pub images: usize,
    /// Harmonic images an update relights (`B²`; the cells' count for band 0).
    pub harmonic_images: usize,
    /// The window on the light's coefficients (`none` for the cells' rows).
    pub window: String,
    /// Relative RMSE of object radiance against the truth.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the floor's shadow ratio against the truth (the cells' rows: the rig
    /// images the object only; its shadows come from the bundle).
    pub rel_rmse_shadow: Option<f64>,
}

/// Relative RMSE of `got` against `truth` at `pixels` (`got` in their order).
pub fn object_error(got: &[[f32; 3]], truth: &[[f32; 3]], pixels: &[u32]) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (g, &px) in got.iter().zip(pixels) {
        for (gc, tc) in g.iter().zip(&truth[px as usize]) {
            let t = f64::from(*tc);
            num += (f64::from(*gc) - t).powi(2);
            den += t * t;
        }
    }
    if den > 0.0 { (num / den).sqrt() } else { 0.0 }
}

/// The harmonics of band `band` out of those of a larger band (the first `band²` per cell).
pub fn prefix(all: &CellHarmonics, band: u32) -> CellHarmonics {
    let (h_all, h) = (harmonic_count(all.band), harmonic_count(band));
    CellHarmonics {
        band,
        means: all
            .means
            .chunks(h_all)
            .flat_map(|c| c[..h].iter().copied())
            .collect(),
        solid_angles: all.solid_angles.clone(),
    }
}
