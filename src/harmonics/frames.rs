//! Harmonic images as a transport representation: each of a bundle's plane sets projected onto
//! the harmonics of band `B`,
//!
//! ```text
//! H_lm = Σ_i ȳ_lm,i T_i          (per pixel, for T°, Tˢ and D)
//! ```
//!
//! stored dense, and an update's blend `Σ_lm L_lm H_lm` with `L_lm` from the cell radiances
//! ([`CellHarmonics::light_coefficients`]): `B²` frames read per update, whatever the sky, against
//! the cells' pruned hundreds. The sums are exactly the bundle's blend under the band-limited
//! light ([`super::band_limited_weights`], linearity), so they go through the same composite.
//! `relight bench trade` measures it (method `harmonics`, parameter `B`).

use super::cells::CellHarmonics;
use super::sh::harmonic_count;
use crate::blend::BlendSums;
use crate::bundle::{Bundle, PlaneSet};
use glam::Vec3;
use rayon::prelude::*;

/// A flat bundle's planes projected onto the harmonics of one band.
#[derive(Debug, Clone)]
pub struct HarmonicFrames {
    cells: CellHarmonics,
    /// `H_lm` per pixel of each set (storage order), `B²` values each, pixel-major.
    sets: [Vec<f32>; 3],
}

impl HarmonicFrames {
    /// Project `bundle`'s planes on `cells`' harmonics (one pass over the bundle: every pixel's
    /// cell values times the `N × B²` table `ȳ`).
    ///
    /// # Panics
    /// If the bundle is nested or RGB (one plane per cell is what is projected), or `cells` is
    /// not of its dome.
    pub fn project(bundle: &Bundle, cells: CellHarmonics) -> Self {
        assert!(bundle.nested().is_none(), "a flat bundle");
        assert_eq!(bundle.channels(), 1, "one plane per cell");
        let n = bundle.sources();
        let h = harmonic_count(cells.band);
        assert_eq!(cells.means.len(), n * h, "ȳ of the bundle's dome");
        let set = |s: PlaneSet| {
            let layout = bundle.set_layout(s);
            let tiles: Vec<Vec<f32>> = layout
                .tiles
                .par_iter()
                .enumerate()
                .map(|(t, range)| {
                    let len = range.len();
                    let mut out = vec![0.0f32; len * h];
                    let mut values = vec![0.0f32; len];
                    for i in 0..n {
                        let plane = bundle.plane(s, t, i);
                        for (j, v) in values.iter_mut().enumerate() {
                            *v = plane.get(j);
                        }
                        let y = &cells.means[i * h..(i + 1) * h];
                        for (j, &v) in values.iter().enumerate() {
                            if v == 0.0 {
                                continue;
                            }
                            for (o, &y) in out[j * h..(j + 1) * h].iter_mut().zip(y) {
                                *o += (y * f64::from(v)) as f32;
                            }
                        }
                    }
                    out
                })
                .collect();
            tiles.concat()
        };
        Self {
            sets: [
                set(PlaneSet::Object),
                set(PlaneSet::Unshadowed),
                set(PlaneSet::Shadow),
            ],
            cells,
        }
    }

    /// The band `B`.
    pub fn band(&self) -> u32 {
        self.cells.band
    }

    /// `Σ_lm L_lm H_lm` of every set into `sums` (resized) for cell radiances `weights`; returns
    /// the bytes of harmonic images read.
    ///
    /// # Panics
    /// If `weights` does not have one radiance per cell.
    pub fn blend_into(&self, weights: &[Vec3], sums: &mut BlendSums) -> u64 {
        let l: Vec<Vec3> = self
            .cells
            .light_coefficients(weights)
            .iter()
            .map(|c| c.as_vec3())
            .collect();
        let h = l.len();
        let out = [&mut sums.object, &mut sums.unshadowed, &mut sums.shadow];
        for (o, set) in out.into_iter().zip(&self.sets) {
            o.resize(set.len() / h, [0.0; 3]);
            o.par_chunks_mut(1024)
                .zip(set.par_chunks(1024 * h))
                .for_each(|(o, set)| {
                    for (o, px) in o.iter_mut().zip(set.chunks_exact(h)) {
                        let v: Vec3 = px.iter().zip(&l).map(|(&v, l)| *l * v).sum();
                        *o = v.to_array();
                    }
                });
        }
        sums.object_radiance.clear();
        self.sets.iter().map(|s| 4 * s.len() as u64).sum()
    }
}
