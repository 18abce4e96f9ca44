//! A sampled object in the pipeline (paper §4; `[object] harmonics = "object.harm.exr"`): its
//! harmonic images `H_lm` — from `relight sample harmonics`, over a rig's captures or a real
//! turntable's — relit at every lighting update as
//!
//! ```text
//! I_o(p) = Σ_lm L_lm H_lm(p),      L_lm = Σ_i r_i ΔΩ_i ȳ_lm,i
//! ```
//!
//! with `r_i` the update's cell radiances (all cells: pruning is the shadows' business) and
//! `ȳ_lm,i` each cell's mean of each harmonic ([`CellHarmonics`]), each band scaled by
//! `[object] window`'s `σ_l` ([`ShWindow`]). The object's pixels show
//! `I_o`; its shadows still come from the bundle's `S_i`/`D_i`. The cost is `B²` multiply-adds
//! per object pixel and channel, independent of the cells kept.

use super::cells::CellHarmonics;
use super::sh::{harmonic_count, sh_index};
use super::window::ShWindow;
use crate::dome::Dome;
use glam::Vec3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Largest band a harmonics file may hold (`B²` = 1024 images).
pub const MAX_BAND: u32 = 32;

/// A harmonic-image object restricted to the bundle's object pixels.
#[derive(Debug, Clone)]
pub struct ObjectHarmonics {
    band: u32,
    cells: CellHarmonics,
    /// `σ_l` per harmonic ([`ShWindow`]).
    window: Vec<f64>,
    /// `H_lm` per object pixel (storage order), `B²` RGB values each, pixel-major.
    images: Vec<[f32; 3]>,
}

/// Why a harmonics file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum HarmonicsError {
    /// The file cannot be read.
    #[error("[object] harmonics {path}: {why}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// The file does not hold a complete set of bands.
    #[error(
        "[object] harmonics {path}: {why}; expected the layers H_l_m for l < B, |m| ≤ l that \
         `relight sample harmonics` writes"
    )]
    Layers {
        /// The file.
        path: PathBuf,
        /// What is missing or extra.
        why: String,
    },
    /// Another image size than the camera's.
    #[error(
        "[object] harmonics {path}: the images are {got_width}x{got_height}, the camera \
         {width}x{height} (capture them with this pipeline's camera)"
    )]
    Size {
        /// The file.
        path: PathBuf,
        /// Its size.
        got_width: usize,
        /// Its size.
        got_height: usize,
        /// The camera's.
        width: u32,
        /// The camera's.
        height: u32,
    },
}

impl ObjectHarmonics {
    /// Read `path` (EXR layers `H_l_m`, the camera's size) and keep `object_pixels` (raster
    /// indices in the bundle's storage order) of each layer; `dome` is the bundle's.
    ///
    /// # Errors
    /// [`HarmonicsError`] naming the file: unreadable, a missing or unexpected layer, another
    /// size, a value that is not finite.
    pub fn load(
        path: &Path,
        dome: &Dome,
        object_pixels: &[u32],
        size: (u32, u32),
    ) -> Result<Self, HarmonicsError> {
        let read = |why: String| HarmonicsError::Read {
            path: path.to_path_buf(),
            why,
        };
        let (w, h) = crate::image_io::exr_size(path).map_err(read)?;
        if (w, h) != (size.0 as usize, size.1 as usize) {
            return Err(HarmonicsError::Size {
                path: path.to_path_buf(),
                got_width: w,
                got_height: h,
                width: size.0,
                height: size.1,
            });
        }
        let (_, _, layers) =
            crate::image_io::read_exr_layers(path, Some(object_pixels)).map_err(read)?;
        let bad = |why: String| HarmonicsError::Layers {
            path: path.to_path_buf(),
            why,
        };
        let band = (layers.len() as f64).sqrt().round() as u32;
        if layers.is_empty() || harmonic_count(band) != layers.len() || band > MAX_BAND {
            return Err(bad(format!(
                "{} layers is not B² for a band B in 1..={MAX_BAND}",
                layers.len()
            )));
        }
        let mut ordered: Vec<Option<&[[f32; 3]]>> = vec![None; layers.len()];
        for (name, px) in &layers {
            let (l, m) =
                parse_name(name).ok_or_else(|| bad(format!("a layer is named {name:?}")))?;
            if l >= band || m.unsigned_abs() > l {
                return Err(bad(format!("layer {name} is outside band {band}")));
            }
            ordered[sh_index(l, m)] = Some(px);
        }
        let mut complete = Vec::with_capacity(ordered.len());
        for l in 0..band {
            for m in -(l as i32)..=(l as i32) {
                complete.push(
                    ordered[sh_index(l, m)].ok_or_else(|| {
                        bad(format!("no layer H_{l}_{m} (another appears twice)"))
                    })?,
                );
            }
        }
        // Harmonic images of another object or pose are zero on much of this one.
        let dark = (0..object_pixels.len())
            .filter(|&k| complete.iter().all(|l| l[k] == [0.0; 3]))
            .count();
        if dark * 10 > object_pixels.len() {
            return Err(bad(format!(
                "{dark} of the object's {} pixels are zero in every layer: were the images \
                 taken with this pipeline's camera, of this object?",
                object_pixels.len()
            )));
        }
        let identity: Vec<u32> = (0..object_pixels.len() as u32).collect();
        Ok(Self::from_layers(dome, band, &complete, &identity))
    }

    /// From layers in SH order ([`sh_index`]), keeping `object_pixels` (indices into each layer)
    /// in that order.
    ///
    /// # Panics
    /// If there are not `B²` layers or a pixel index is outside a layer.
    pub fn from_layers(
        dome: &Dome,
        band: u32,
        layers: &[&[[f32; 3]]],
        object_pixels: &[u32],
    ) -> Self {
        let n = harmonic_count(band);
        assert_eq!(layers.len(), n, "B² layers");
        let mut images = Vec::with_capacity(n * object_pixels.len());
        for &p in object_pixels {
            images.extend(layers.iter().map(|l| l[p as usize]));
        }
        Self {
            band,
            // ȳ on an 8 × 8 grid per cell, as `relight bench harmonics` projects.
            cells: CellHarmonics::new(dome, band, 8),
            window: ShWindow::None.factors(band),
            images,
        }
    }

    /// Relight through `window` ([`ShWindow`]; none by default).
    pub fn with_window(mut self, window: ShWindow) -> Self {
        self.window = window.factors(self.band);
        self
    }

    /// The band `B` (`B²` harmonic images).
    pub fn band(&self) -> u32 {
        self.band
    }

    /// The object's pixels.
    pub fn pixels(&self) -> usize {
        self.images.len() / harmonic_count(self.band)
    }

    /// `I_o` per object pixel (storage order) for cell radiances `weights` (one per cell of the
    /// dome), into `out` (resized).
    ///
    /// # Panics
    /// If `weights` does not have one radiance per cell.
    pub fn relight_into(&self, weights: &[Vec3], out: &mut Vec<[f32; 3]>) {
        self.relight_with_sources(weights, &[], out);
    }

    /// [`Self::relight_into`] with small sources of their own beside the cells (`[run] sun`):
    /// each `(ω, L·ΔΩ)` adds `L ΔΩ Y_lm(ω)` to the light's coefficients, the disk taken as a point
    /// (a sun is far narrower than any band here resolves).
    ///
    /// # Panics
    /// If `weights` does not have one radiance per cell.
    pub fn relight_with_sources(
        &self,
        weights: &[Vec3],
        sources: &[(glam::DVec3, Vec3)],
        out: &mut Vec<[f32; 3]>,
    ) {
        let mut coefficients = self.cells.light_coefficients(weights);
        let mut y = Vec::new();
        for (dir, power) in sources {
            super::sh::real_sh(self.band, *dir, &mut y);
            for (c, y) in coefficients.iter_mut().zip(&y) {
                *c += power.as_dvec3() * *y;
            }
        }
        let l: Vec<Vec3> = coefficients
            .iter()
            .zip(&self.window)
            .map(|(c, s)| (*c * *s).as_vec3())
            .collect();
        let n = l.len();
        out.resize(self.pixels(), [0.0; 3]);
        out.par_chunks_mut(1024)
            .zip(self.images.par_chunks(1024 * n))
            .for_each(|(o, h)| {
                for (o, h) in o.iter_mut().zip(h.chunks_exact(n)) {
                    let v: Vec3 = h.iter().zip(&l).map(|(h, l)| Vec3::from(*h) * *l).sum();
                    *o = v.to_array();
                }
            });
    }
}

/// `H_l_m` → `(l, m)`.
fn parse_name(name: &str) -> Option<(u32, i32)> {
    let rest = name.strip_prefix("H_")?;
    let (l, m) = rest.split_once('_')?;
    Some((l.parse().ok()?, m.parse().ok()?))
}
