//! Continuous distant illumination: what the truth renderer (and, later, the synthetic probe) sees.
//!
//! An environment gives linear RGB radiance for every direction of the scene frame (z up). The truth
//! renderer integrates it on a fine quadrature grid after averaging it over each grid cell
//! ([`Environment::cell_means`]), so small bright sources (a sun) keep their energy exactly.

mod cells;
mod dynamic;
mod latlong;
mod sky;

pub use cells::CellsEnv;
pub use dynamic::MixedSky;
pub use latlong::{LatLongEnv, LatLongError};
pub use sky::{ProceduralSky, SUN_ANGULAR_RADIUS, SkyError, Sun};

use crate::dome::RingPartition;
use glam::DVec3;

/// Distant light as a function of direction.
pub trait Environment: Sync {
    /// Radiance arriving from unit direction `d` (scene frame), linear RGB.
    fn radiance(&self, d: DVec3) -> DVec3;

    /// Mean radiance over each cell of `grid`. The default averages an 8×8 grid of samples per cell;
    /// environments with features smaller than that override it.
    fn cell_means(&self, grid: &RingPartition) -> Vec<DVec3> {
        supersampled_means(self, grid, 8)
    }

    /// Each cell's radiance-weighted mean direction, where the environment knows it better than
    /// the cell's centre (a lat-long map's one-texel sun); `None`: the centres.
    fn cell_centroids(&self, grid: &RingPartition) -> Option<Vec<DVec3>> {
        let _ = grid;
        None
    }

    /// Small bright disks (the sun, lamps) that [`Self::radiance`] includes, so that renderers can
    /// integrate them exactly instead of hoping a sample lands on them.
    fn disks(&self) -> Vec<Sun> {
        Vec::new()
    }

    /// Radiance without the disks of [`Self::disks`].
    fn radiance_without_disks(&self, d: DVec3) -> DVec3 {
        self.radiance(d)
    }
}

/// No distant light at all: what a closed room's near sources ([`crate::near`]) are lit beside.
#[derive(Debug, Clone, Copy, Default)]
pub struct Dark;

impl Environment for Dark {
    fn radiance(&self, _: DVec3) -> DVec3 {
        DVec3::ZERO
    }
}

/// An environment without its small bright disks ([`Environment::radiance_without_disks`]):
/// the sky that a grid averages while the disks are integrated apart.
pub struct WithoutDisks<'a>(pub &'a dyn Environment);

impl Environment for WithoutDisks<'_> {
    fn radiance(&self, d: DVec3) -> DVec3 {
        self.0.radiance_without_disks(d)
    }
}

/// Average `env` over each cell of `grid` on a `k × k` grid of cell-centred samples.
pub fn supersampled_means<E: Environment + ?Sized>(
    env: &E,
    grid: &RingPartition,
    k: u32,
) -> Vec<DVec3> {
    use rayon::prelude::*;
    let kf = f64::from(k);
    (0..grid.len() as u32)
        .into_par_iter()
        .map(|i| {
            let b = grid.bounds(i);
            let mut sum = DVec3::ZERO;
            for a in 0..k {
                for c in 0..k {
                    sum += env.radiance(
                        b.direction((f64::from(a) + 0.5) / kf, (f64::from(c) + 0.5) / kf),
                    );
                }
            }
            sum / (kf * kf)
        })
        .collect()
}

/// Errors naming an environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// A procedural sky name or parameter is wrong.
    #[error(transparent)]
    Sky(#[from] SkyError),
    /// An EXR file is unusable.
    #[error(transparent)]
    LatLong(#[from] LatLongError),
}

/// Open `--env` / `--sky`: a procedural sky name (see [`ProceduralSky::parse`]) or a lat-long `.exr`.
///
/// # Errors
/// [`EnvError`] naming what is wrong.
pub fn open_environment(name: &str) -> Result<Box<dyn Environment>, EnvError> {
    if name.to_ascii_lowercase().ends_with(".exr") {
        Ok(Box::new(LatLongEnv::open(std::path::Path::new(name))?))
    } else {
        Ok(Box::new(ProceduralSky::parse(name)?))
    }
}
