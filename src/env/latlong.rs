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

    fn direction_of(&self, u: f64, v: f64) -> DVec3 {
        let elev = 0.5 * PI - v / self.height as f64 * PI;
        let phi = PI - u / self.width as f64 * TAU + self.rotation;
        DVec3::new(elev.cos() * phi.cos(), elev.cos() * phi.sin(), elev.sin())
    }
}

impl Environment for LatLongEnv {
    fn radiance(&self, d: DVec3) -> DVec3 {
        let t = self.texels[self.texel_of(d)];
        DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]))
    }

    /// Every texel is split into sub-texels no larger than a sixteenth of a grid cell, each added with
    /// its exact solid angle to the cell holding its centre: energy is kept, a sun one texel wide
    /// stays where it is.
    fn cell_means(&self, grid: &RingPartition) -> Vec<DVec3> {
        let area = grid.cell_solid_angle();
        let texel_max = (TAU / self.width as f64) * (PI / self.height as f64);
        let sub = ((16.0 * texel_max / area).sqrt().ceil() as usize).clamp(1, 8);
        let mut sums = vec![DVec3::ZERO; grid.len()];
        let mut weights = vec![0.0f64; grid.len()];
        let (w, h, s) = (self.width, self.height, sub as f64);
        for y in 0..h {
            for sy in 0..sub {
                let v0 = y as f64 + sy as f64 / s;
                let v1 = v0 + 1.0 / s;
                let (e0, e1) = (0.5 * PI - v0 / h as f64 * PI, 0.5 * PI - v1 / h as f64 * PI);
                let band = (e0.sin() - e1.sin()) * (TAU / w as f64) / s;
                for x in 0..w {
                    let t = self.texels[y * w + x];
                    let l = DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]));
                    for sx in 0..sub {
                        let u = x as f64 + (sx as f64 + 0.5) / s;
                        if let Some(i) = grid.cell_of(self.direction_of(u, 0.5 * (v0 + v1))) {
                            sums[i as usize] += l * band;
                            weights[i as usize] += band;
                        }
                    }
                }
            }
        }
        sums.iter()
            .zip(&weights)
            .enumerate()
            .map(|(i, (s, &wt))| {
                if wt > 0.0 {
                    *s / wt
                } else {
                    self.radiance(grid.bounds(i as u32).centre())
                }
            })
            .collect()
    }
}
