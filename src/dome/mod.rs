//! The light dome: distant illumination split into `n` area sources ("cells").
//!
//! Cells are equal-area `(z, φ)` rectangles of a [`RingPartition`] over the part of the sphere that the
//! probe observes, in the scene frame (z up). There is exactly one [`Dome::cell_of`]: the bake, the probe
//! sampler and the truth renderer's environment all call it.

mod nested;
mod partition;
mod sampler;

pub use nested::NestedDome;
pub use partition::{CellBounds, PartitionError, Ring, RingPartition};
pub use sampler::{CellSampler, sin_cos_small};

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

/// The part of the sphere of directions the dome covers (and the probe observes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, tag = "kind")]
pub enum Domain {
    /// `z ≥ 0`: an upward fisheye with a 180° field of view. Below the horizon the ground blocks
    /// distant light, so nothing is lost for surfaces on or above the ground plane.
    #[default]
    UpperHemisphere,
    /// The whole sphere, for 360° probes.
    Sphere,
    /// `elevation ≥ min_elevation_deg`: a probe whose view stops above the horizon.
    AboveElevation {
        /// Lowest observed elevation, degrees, in `(-90, 90)`.
        min_elevation_deg: f64,
    },
}

impl Domain {
    /// Lowest observed `z = sin(elevation)`.
    pub fn z_lo(&self) -> f64 {
        match self {
            Domain::UpperHemisphere => 0.0,
            Domain::Sphere => -1.0,
            Domain::AboveElevation { min_elevation_deg } => min_elevation_deg.to_radians().sin(),
        }
    }

    /// Solid angle of the domain, steradians: `2π(1 − z_lo)`.
    pub fn solid_angle(&self) -> f64 {
        std::f64::consts::TAU * (1.0 - self.z_lo())
    }
}

/// What defines a dome: enough to rebuild it bit for bit (it is stored in bundles).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomeSpec {
    /// Number of cells.
    #[serde(default = "DomeSpec::default_cells")]
    pub cells: u32,
    /// Which part of the sphere.
    #[serde(default)]
    pub domain: Domain,
}

impl DomeSpec {
    fn default_cells() -> u32 {
        400
    }
}

impl Default for DomeSpec {
    fn default() -> Self {
        Self {
            cells: Self::default_cells(),
            domain: Domain::UpperHemisphere,
        }
    }
}

/// Errors building a dome.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DomeError {
    /// The partition could not be built.
    #[error("dome: {0}")]
    Partition(#[from] PartitionError),
    /// A minimum elevation outside (-90°, 90°).
    #[error("dome: min_elevation_deg must be in (-90, 90), got {0}")]
    BadElevation(f64),
    /// More cells than [`crate::bounds::MAX_DOME_CELLS`] on one level.
    #[error("dome: {what} = {cells} is out of bounds: expected 1..={max}", max = crate::bounds::MAX_DOME_CELLS)]
    TooManyCells {
        /// Which level (`cells`, or `cells × fine_split²`).
        what: &'static str,
        /// How many were asked for.
        cells: u64,
    },
}

/// One area source.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Unit direction of the cell's centre (scene frame).
    pub centre: Vec3,
    /// Solid angle, steradians.
    pub solid_angle: f64,
    /// The cell as a `(z, φ)` rectangle.
    pub bounds: CellBounds,
    /// Cells sharing an edge or a corner with this one.
    pub neighbours: Vec<u32>,
    /// Unit centre in f64 ([`CellBounds::centre`]).
    pub axis: DVec3,
    /// `∫_cell ω dω` ([`CellBounds::moment`]).
    pub moment: DVec3,
    /// `(cos ρ, sin ρ)` of the largest angle `ρ` between `axis` and the boundary points that
    /// [`CellBounds::clipped_cosine_integral`] checks: a normal whose horizon stays farther than
    /// `ρ` from the axis sees the cell whole or not at all ([`Cell::cosine_integral`]).
    pub spread: (f64, f64),
    /// The cell's sample directions for the bake ([`CellBounds::sampler`]).
    pub sampler: CellSampler,
}

impl Cell {
    /// `∫_cell max(0, n·ω) dω`, equal to [`CellBounds::clipped_cosine_integral`] bit for bit but
    /// without its boundary scan where the cell's spread already decides: with `α` the angle
    /// between `n` and the axis, every boundary point has `n·ω ≥ cos(α + ρ)` and `≤ cos(α − ρ)`,
    /// so where those clear the scan's margin the scan would take the same branch.
    pub fn cosine_integral(&self, n: DVec3) -> f64 {
        let (cr, sr) = self.spread;
        if cr > 0.0 {
            let ca = n.dot(self.axis);
            let sa = (1.0 - ca * ca).max(0.0).sqrt();
            if ca * cr - sa * sr >= CellBounds::HORIZON_MARGIN {
                return n.dot(self.moment);
            }
            if ca * cr + sa * sr <= -CellBounds::HORIZON_MARGIN {
                return 0.0;
            }
        }
        self.bounds.clipped_cosine_integral(n)
    }
}

/// Summary of how even the cells are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CellSpread {
    /// Smallest cell solid angle, sr.
    pub min_sr: f64,
    /// Largest cell solid angle, sr.
    pub max_sr: f64,
    /// Sum of all cells, sr (the domain's solid angle).
    pub total_sr: f64,
    /// Largest ratio of a cell's angular height to its angular width at its centre (1 = square).
    pub max_aspect: f64,
}

/// The light dome. See the module docs.
#[derive(Debug, Clone)]
pub struct Dome {
    spec: DomeSpec,
    partition: RingPartition,
    cells: Vec<Cell>,
}

impl Dome {
    /// Build the dome described by `spec`.
    ///
    /// # Errors
    /// [`DomeError`] for zero cells, more than [`crate::bounds::MAX_DOME_CELLS`], or an elevation outside
    /// (-90°, 90°). Checked before anything is built.
    pub fn new(spec: DomeSpec) -> Result<Self, DomeError> {
        if u64::from(spec.cells) > crate::bounds::MAX_DOME_CELLS {
            return Err(DomeError::TooManyCells {
                what: "cells",
                cells: spec.cells.into(),
            });
        }
        if let Domain::AboveElevation { min_elevation_deg } = spec.domain
            && !(min_elevation_deg > -90.0 && min_elevation_deg < 90.0)
        {
            return Err(DomeError::BadElevation(min_elevation_deg));
        }
        let partition = RingPartition::new(spec.cells, spec.domain.z_lo())?;
        Ok(Self::from_partition(spec, partition))
    }

    /// A dome over an already-built partition (`spec.cells` is taken from it).
    fn from_partition(mut spec: DomeSpec, partition: RingPartition) -> Self {
        spec.cells = partition.len() as u32;
        let cells = (0..spec.cells)
            .map(|i| {
                let bounds = partition.bounds(i);
                let axis = bounds.centre();
                // A hair over the largest angle, so that rounding never makes it too small.
                let rho = bounds
                    .boundary_points()
                    .map(|d| axis.dot(d).clamp(-1.0, 1.0).acos())
                    .fold(0.0, f64::max)
                    + 1e-9;
                Cell {
                    centre: axis.as_vec3(),
                    solid_angle: bounds.solid_angle(),
                    axis,
                    moment: bounds.moment(),
                    spread: (rho.cos(), rho.sin()),
                    sampler: bounds.sampler(),
                    bounds,
                    neighbours: neighbours_of(&partition, i),
                }
            })
            .collect();
        Self {
            spec,
            partition,
            cells,
        }
    }

    /// The default: 400 cells over the upper hemisphere.
    pub fn default_hemisphere() -> Self {
        // The default spec is valid by construction.
        Self::new(DomeSpec::default()).unwrap_or_else(|_| unreachable!())
    }

    /// What this dome was built from. (The fine level of a [`NestedDome`] is not rebuilt by
    /// `Dome::new` of its spec: rebuild it through `NestedDome::new`.)
    pub fn spec(&self) -> DomeSpec {
        self.spec
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Always false: a dome has at least one cell.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// The cells.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// The underlying partition.
    pub fn partition(&self) -> &RingPartition {
        &self.partition
    }

    /// The cell that direction `d` (scene frame) belongs to; `None` below the observed domain or for a
    /// non-finite or zero direction. This is the one cell function of the whole program.
    #[inline]
    pub fn cell_of(&self, d: Vec3) -> Option<u32> {
        self.partition.cell_of_f32(d)
    }

    /// [`Self::cell_of`] in double precision.
    #[inline]
    pub fn cell_of_f64(&self, d: DVec3) -> Option<u32> {
        self.partition.cell_of(d)
    }

    /// How even the cells are.
    pub fn spread(&self) -> CellSpread {
        let mut s = CellSpread {
            min_sr: f64::INFINITY,
            max_sr: 0.0,
            total_sr: 0.0,
            max_aspect: 0.0,
        };
        for c in &self.cells {
            s.min_sr = s.min_sr.min(c.solid_angle);
            s.max_sr = s.max_sr.max(c.solid_angle);
            s.total_sr += c.solid_angle;
            let b = &c.bounds;
            let height = b.z_bottom.acos() - b.z_top.acos();
            let zc = 0.5 * (b.z_top + b.z_bottom);
            let width = b.phi_width * (1.0 - zc * zc).sqrt();
            if b.phi_width < std::f64::consts::TAU && width > 0.0 {
                s.max_aspect = s.max_aspect.max((height / width).max(width / height));
            }
        }
        s
    }
}

/// Cells adjacent to cell `i`: same ring left and right, and overlapping cells of the rings above and
/// below (azimuth intervals that overlap or touch).
fn neighbours_of(p: &RingPartition, i: u32) -> Vec<u32> {
    let rings = p.rings();
    let r = p.ring_containing_cell(i);
    let ring = &rings[r];
    let b = p.bounds(i);
    let mut out = Vec::new();
    if ring.count > 1 {
        let k = i - ring.first;
        out.push(ring.first + (k + 1) % ring.count);
        out.push(ring.first + (k + ring.count - 1) % ring.count);
    }
    for adj in [r.wrapping_sub(1), r + 1] {
        let Some(other) = rings.get(adj) else {
            continue;
        };
        for j in other.first..other.first + other.count {
            let ob = p.bounds(j);
            if other.count == 1 || ring.count == 1 || arcs_touch(&b, &ob) {
                out.push(j);
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out.retain(|&j| j != i);
    out
}

/// Whether the azimuth intervals of two cells overlap or share an end, modulo 2π.
fn arcs_touch(a: &CellBounds, b: &CellBounds) -> bool {
    use std::f64::consts::TAU;
    const SLACK: f64 = 1e-9;
    let d = (b.phi_start - a.phi_start).rem_euclid(TAU);
    // b starts inside a, or a starts inside b.
    d <= a.phi_width + SLACK || TAU - d <= b.phi_width + SLACK
}
