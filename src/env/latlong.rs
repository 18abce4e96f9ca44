//! Latitude–longitude HDR environments from OpenEXR files (for example an HDRI a user downloaded).
//!
//! Pixel `(u, v)` of a `W × H` image is the direction at elevation `β = π/2 − π(v + ½)/H` and azimuth
//! `φ = π − 2π(u + ½)/W` (the image centre looks along +x, and the image runs clockwise seen from
//! above, as a panorama seen from inside). `rotation_deg` turns the environment about z.

use super::Environment;
use crate::dome::RingPartition;
use glam::DVec3;
use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};

/// An EXR file that cannot be used as an environment.
#[derive(Debug, thiserror::Error)]
pub enum LatLongError {
    /// The file cannot be read as RGBA EXR.
    #[error("cannot read environment {path}: {why}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        why: String,
    },
    /// Not a 2:1 image.
    #[error(
        "environment {path} is {width}x{height}; a lat-long map is twice as wide as it is high"
    )]
    NotLatLong {
        /// The file.
        path: PathBuf,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
}

/// A lat-long environment map in linear RGB.
#[derive(Debug, Clone)]
pub struct LatLongEnv {
    width: usize,
    height: usize,
    texels: Vec<[f32; 3]>,
    rotation: f64,
}

impl LatLongEnv {
    /// An environment from texels (row-major, top row = zenith side).
    ///
    /// # Panics
    /// If `texels.len() != width * height`.
    pub fn from_texels(width: usize, height: usize, texels: Vec<[f32; 3]>) -> Self {
        assert_eq!(texels.len(), width * height);
        Self {
            width,
            height,
            texels,
            rotation: 0.0,
        }
    }

    /// Turn the environment by `degrees` about the scene's z axis.
    pub fn rotated(mut self, degrees: f64) -> Self {
        self.rotation = degrees.to_radians();
        self
    }

    /// Read the first RGB(A) layer of an EXR file. Non-finite and negative texels read as 0.
    ///
    /// # Errors
    /// [`LatLongError`] naming the file.
    pub fn open(path: &Path) -> Result<Self, LatLongError> {
        let (width, height, texels) =
            crate::image_io::read_exr_rgb(path).map_err(|why| LatLongError::Read {
                path: path.to_path_buf(),
                why,
            })?;
        if width != 2 * height {
            return Err(LatLongError::NotLatLong {
                path: path.to_path_buf(),
                width,
                height,
            });
        }
        Ok(Self::from_texels(width, height, texels))
    }

    /// The direction at continuous texel coordinates `(u, v)` (texel `x` spans `u ∈ [x, x+1]`) of
    /// a `width × height` map, unrotated: the inverse of [`Self::texel_of`]'s mapping.
    pub fn direction(u: f64, v: f64, width: usize, height: usize) -> DVec3 {
        let beta = 0.5 * PI - PI * v / height as f64;
        let phi = PI - TAU * u / width as f64;
        DVec3::new(beta.cos() * phi.cos(), beta.cos() * phi.sin(), beta.sin())
    }

    fn texel_of(&self, d: DVec3) -> usize {
        let d = d.normalize_or_zero();
        let elev = d.z.clamp(-1.0, 1.0).asin();
        let phi = d.y.atan2(d.x) - self.rotation;
        let u = ((PI - phi) / TAU).rem_euclid(1.0) * self.width as f64;
        let v = (0.5 * PI - elev) / PI * self.height as f64;
        let x = (u as usize).min(self.width - 1);
        let y = (v.max(0.0) as usize).min(self.height - 1);
        y * self.width + x
    }
}

impl Environment for LatLongEnv {
    fn radiance(&self, d: DVec3) -> DVec3 {
        let t = self.texels[self.texel_of(d)];
        DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]))
    }

    /// Exact: a texel and a grid cell are both `(z, φ)` rectangles (rows of equal elevation
    /// steps, columns of equal azimuth; rings of equal-azimuth segments), so their overlap's solid
    /// angle is `Δz·Δφ` of the two intervals' intersections. Each cell's mean is
    ///
    /// ```text
    /// L̄_k = Σ_texels L_t · |Ω_t ∩ Ω_k| / |Ω_k|
    /// ```
    ///
    /// so `Σ_k L̄_k |Ω_k| = Σ_t L_t |Ω_t|` over the grid's zone: the total power is the texels'
    /// to rounding, a sun one texel wide lands exactly in the cells it overlaps, and a constant
    /// map gives that constant in every cell. (The sub-texel sampling this replaced divided by the
    /// solid angle of the sub-texels whose centres fell in the cell, 0.68–1.25 of the cell's own
    /// at 65 536 cells, and scaled a small sun by that ratio.)
    fn cell_means(&self, grid: &RingPartition) -> Vec<DVec3> {
        let area = grid.cell_solid_angle();
        self.integrate(grid)
            .0
            .into_iter()
            .map(|s| s / area)
            .collect()
    }

    /// The luminance-weighted mean direction of each cell, `Σ_t Y_t ∫_{Ω_t ∩ Ω_k} ω dω`
    /// normalized, in closed form ([`crate::dome::CellBounds::moment`] of each overlap): where in
    /// its cell a one-texel sun sits. (A cell with no light keeps its centre.)
    fn cell_centroids(&self, grid: &RingPartition) -> Option<Vec<DVec3>> {
        let moments = self.integrate(grid).1;
        Some(
            moments
                .into_iter()
                .enumerate()
                .map(|(k, m)| {
                    if m.length() > 0.0 {
                        m.normalize()
                    } else {
                        grid.bounds(k as u32).centre()
                    }
                })
                .collect(),
        )
    }
}

impl LatLongEnv {
    /// Per cell of `grid`: `Σ_t L_t |Ω_t ∩ Ω_k|` and `Σ_t Y_t ∫_{Ω_t ∩ Ω_k} ω dω` (`Y` the texel's
    /// Rec. 709 luminance), over every overlap of a texel and a cell.
    fn integrate(&self, grid: &RingPartition) -> (Vec<DVec3>, Vec<DVec3>) {
        use rayon::prelude::*;
        let (w, h) = (self.width, self.height);
        let rings = grid.rings();
        let d_phi = TAU / w as f64;
        let zero = || (vec![DVec3::ZERO; grid.len()], vec![DVec3::ZERO; grid.len()]);
        (0..h)
            .into_par_iter()
            .fold(zero, |(mut sums, mut moments), y| {
                // Row y spans elevations π/2 − π·[y, y+1]/H: z from cos(πy/H) down.
                let z_top = (PI * y as f64 / h as f64).cos();
                let z_bottom = (PI * (y + 1) as f64 / h as f64).cos();
                for ring in rings {
                    let (zt, zb) = (ring.z_top.min(z_top), ring.z_bottom.max(z_bottom));
                    if zt <= zb {
                        continue;
                    }
                    let seg = ring.segment_width();
                    for x in 0..w {
                        let t = self.texels[y * w + x];
                        if t == [0.0; 3] {
                            continue;
                        }
                        let l = DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]));
                        let lum = crate::color::luminance(l.as_vec3()) as f64;
                        // Column x spans φ = π − 2π·[x+1, x]/W + rotation.
                        let a = PI - (x + 1) as f64 * d_phi + self.rotation;
                        let start = (a - ring.phi_offset).rem_euclid(TAU);
                        let end = start + d_phi;
                        let mut j = (start / seg).floor();
                        while j * seg < end {
                            let lo = (j * seg).max(start);
                            let hi = ((j + 1.0) * seg).min(end);
                            if hi > lo {
                                let k = ring.first as usize + (j as usize % ring.count as usize);
                                sums[k] += l * ((zt - zb) * (hi - lo));
                                let overlap = crate::dome::CellBounds {
                                    z_top: zt,
                                    z_bottom: zb,
                                    phi_start: ring.phi_offset + lo,
                                    phi_width: hi - lo,
                                };
                                moments[k] += lum * overlap.moment();
                            }
                            j += 1.0;
                        }
                    }
                }
                (sums, moments)
            })
            .reduce(zero, |(mut a, mut b), (c, d)| {
                a.iter_mut().zip(c).for_each(|(x, y)| *x += y);
                b.iter_mut().zip(d).for_each(|(x, y)| *x += y);
                (a, b)
            })
    }

    /// The texels, row-major, top row on the zenith side (as read: non-finite and negative ones 0).
    pub fn texels(&self) -> &[[f32; 3]] {
        &self.texels
    }

    /// Its size, `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}
