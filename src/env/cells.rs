//! A piecewise-constant environment: radiance `r_i` on dome cell `i`, zero outside the dome.
//! Under it, linearity says the truth image is exactly `Σ r_i O_i`.

use super::{Environment, supersampled_means};
use crate::dome::{Dome, RingPartition};
use glam::{DVec3, Vec3};

/// Radiance constant on each cell of a dome.
#[derive(Debug, Clone)]
pub struct CellsEnv {
    dome: Dome,
    radiance: Vec<Vec3>,
}

impl CellsEnv {
    /// `radiance[i]` on cell `i`.
    ///
    /// # Panics
    /// If `radiance.len() != dome.len()`.
    pub fn new(dome: Dome, radiance: Vec<Vec3>) -> Self {
        assert_eq!(radiance.len(), dome.len(), "one radiance per cell");
        Self { dome, radiance }
    }

    /// The per-cell radiance.
    pub fn weights(&self) -> &[Vec3] {
        &self.radiance
    }
}

impl Environment for CellsEnv {
    fn radiance(&self, d: DVec3) -> DVec3 {
        self.dome
            .cell_of_f64(d)
            .map_or(DVec3::ZERO, |i| self.radiance[i as usize].as_dvec3())
    }

    /// 16×16 samples per grid cell: cell edges cut grid cells, and the mean must see where.
    fn cell_means(&self, grid: &RingPartition) -> Vec<DVec3> {
        supersampled_means(self, grid, 16)
    }
}
