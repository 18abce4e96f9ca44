//! Equal-area ring partition of a zone of the sphere of directions.
//!
//! The zone is `z ∈ [z_lo, 1]` in the scene frame (z up): `z_lo = 0` is the upper hemisphere,
//! `z_lo = -1` the whole sphere. It is cut into `n` cells of exactly equal solid angle
//! `A = 2π(1 − z_lo)/n`, following Leopardi's recursive zonal equal-area construction
//! ("A partition of the unit sphere into regions of equal area and small diameter", 2006):
//!
//! - a polar cap of one cell at the zenith (and one at the nadir when the zone is the whole sphere);
//! - collars ("rings") between them, each ring a band `z ∈ [z_bottom, z_top]` cut into `m` equal
//!   azimuth segments `φ ∈ [φ₀ + k·2π/m, φ₀ + (k+1)·2π/m)`.
//!
//! Because `dω = dz dφ`, a rectangle in `(z, φ)` has solid angle `Δz·Δφ`; ring boundaries are placed at
//! `z = 1 − (cells above)·A/2π`, which makes every cell exactly `A`. The number of collars and their
//! cell counts are chosen so that cells are close to square (side ≈ `√A`).
//!
//! Every cell is a `(z, φ)` rectangle, so a cell can be subdivided `k × k` into equal-area children that
//! again form a ring partition: that is how nested domes (fine cells inside coarse parents) stay
//! consistent with one [`RingPartition::cell_of`] per level.

use glam::{DVec3, Vec3};
use std::f64::consts::{PI, TAU};

/// One band of cells between two planes of constant `z`.
#[derive(Debug, Clone, PartialEq)]
pub struct Ring {
    /// Upper boundary (`z = cos θ`), larger than `z_bottom`.
    pub z_top: f64,
    /// Lower boundary.
    pub z_bottom: f64,
    /// Number of equal azimuth segments in the ring.
    pub count: u32,
    /// Index of the ring's first cell in the partition.
    pub first: u32,
    /// Azimuth where segment 0 starts, radians in `[0, 2π)`.
    pub phi_offset: f64,
}

impl Ring {
    /// Azimuth width of one segment, radians.
    pub fn segment_width(&self) -> f64 {
        TAU / f64::from(self.count)
    }
}

/// The bounds of one cell as a `(z, φ)` rectangle. `phi_start + phi_width` may exceed `2π`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellBounds {
    /// Upper `z` boundary.
    pub z_top: f64,
    /// Lower `z` boundary.
    pub z_bottom: f64,
    /// Azimuth where the cell starts, radians.
    pub phi_start: f64,
    /// Azimuth extent, radians.
    pub phi_width: f64,
}

impl CellBounds {
    /// Solid angle of the cell, steradians: `Δz·Δφ`.
    pub fn solid_angle(&self) -> f64 {
        (self.z_top - self.z_bottom) * self.phi_width
    }

    /// The direction at `(u, v) ∈ [0,1]²` of the cell's equal-area parametrization:
    /// `z = z_top − u·Δz`, `φ = φ_start + v·Δφ`. Uniform `(u, v)` gives directions uniform in solid angle.
    pub fn direction(&self, u: f64, v: f64) -> DVec3 {
        let z = self.z_top - u * (self.z_top - self.z_bottom);
        let phi = self.phi_start + v * self.phi_width;
        let s = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(s * phi.cos(), s * phi.sin(), z)
    }

    /// Sign checks of [`CellBounds::clipped_cosine_integral`] stay clear of the horizon by this
    /// much of `n·ω`: between boundary samples ≤ 1/8 of a cell edge apart, `n·ω` departs from its
    /// samples by far less.
    pub const HORIZON_MARGIN: f64 = 0.02;

    /// The points where [`CellBounds::clipped_cosine_integral`] checks the sign of `n·ω`: 9 along
    /// each edge, and the pole of a polar cap (interior there).
    pub fn boundary_points(&self) -> impl Iterator<Item = DVec3> + '_ {
        const EDGE_SAMPLES: usize = 8;
        let edges = (0..=EDGE_SAMPLES).flat_map(move |k| {
            let t = k as f64 / EDGE_SAMPLES as f64;
            [(0.0, t), (1.0, t), (t, 0.0), (t, 1.0)].map(|(u, v)| self.direction(u, v))
        });
        let pole_inside = self.phi_width >= TAU - 1e-12;
        edges.chain(pole_inside.then(|| self.direction(0.0, 0.0)))
    }

    /// `∫_cell ω dω`, in closed form. With it, `∫_cell n·ω dω = n · moment` for any normal `n`
    /// whose horizon does not cut the cell.
    ///
    /// `x: S·(sin φ₁ − sin φ₀)`, `y: S·(cos φ₀ − cos φ₁)`, `z: ½(z_t² − z_b²)·Δφ`, with
    /// `S = ∫ √(1−z²) dz = F(z_t) − F(z_b)`, `F(z) = ½(z√(1−z²) + asin z)`.
    pub fn moment(&self) -> DVec3 {
        let f = |z: f64| 0.5 * (z * (1.0 - z * z).max(0.0).sqrt() + z.clamp(-1.0, 1.0).asin());
        let s = f(self.z_top) - f(self.z_bottom);
        let (p0, p1) = (self.phi_start, self.phi_start + self.phi_width);
        DVec3::new(
            s * (p1.sin() - p0.sin()),
            s * (p0.cos() - p1.cos()),
            0.5 * (self.z_top * self.z_top - self.z_bottom * self.z_bottom) * self.phi_width,
        )
    }

    /// `∫_cell max(0, n·ω) dω` for a unit normal `n`: the cosine-weighted solid angle a surface with
    /// normal `n` sees of the cell, unoccluded.
    ///
    /// Closed form `n · moment()` when `n·ω` keeps one sign over the cell (checked on the boundary, where
    /// a linear function on a sphere patch that excludes `±n` takes its extremes, with a margin);
    /// otherwise a midpoint rule on a `CLIPPED_GRID²` grid, which is exact in `z` for each column.
    pub fn clipped_cosine_integral(&self, n: DVec3) -> f64 {
        const CLIPPED_GRID: usize = 24;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for d in self.boundary_points() {
            let c = n.dot(d);
            lo = lo.min(c);
            hi = hi.max(c);
        }
        if lo >= Self::HORIZON_MARGIN {
            return n.dot(self.moment());
        }
        if hi <= -Self::HORIZON_MARGIN {
            return 0.0;
        }
        let g = CLIPPED_GRID as f64;
        // The grid's directions as `direction` makes them, its trigonometry once per row and
        // column (the same values, bit for bit).
        let z: [f64; CLIPPED_GRID] = std::array::from_fn(|a| {
            let u = (a as f64 + 0.5) / g;
            self.z_top - u * (self.z_top - self.z_bottom)
        });
        let cs: [(f64, f64); CLIPPED_GRID] = std::array::from_fn(|b| {
            let phi = self.phi_start + ((b as f64 + 0.5) / g) * self.phi_width;
            (phi.cos(), phi.sin())
        });
        let mut sum = 0.0;
        for &z in &z {
            let s = (1.0 - z * z).max(0.0).sqrt();
            for &(c, sn) in &cs {
                let d = DVec3::new(s * c, s * sn, z);
                sum += n.dot(d).max(0.0);
            }
        }
        sum * self.solid_angle() / (g * g)
    }

    /// Direction of the cell's centre in its `(z, φ)` parametrization.
    pub fn centre(&self) -> DVec3 {
        self.direction(0.5, 0.5)
    }
}

/// An equal-area partition of `z ∈ [z_lo, 1]` into rings of cells. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct RingPartition {
    rings: Vec<Ring>,
    z_lo: f64,
    n: u32,
}

/// Why a partition cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PartitionError {
    /// Zero cells were asked for.
    #[error("a dome needs at least 1 cell, got 0")]
    NoCells,
    /// The lower boundary of the zone is outside `[-1, 1)`.
    #[error("the lowest observed z must be in [-1, 1), got {0}")]
    BadZone(f64),
}

impl RingPartition {
    /// Cut `z ∈ [z_lo, 1]` into `n` equal-area cells.
    ///
    /// # Errors
    /// [`PartitionError`] when `n == 0` or `z_lo ∉ [-1, 1)`.
    pub fn new(n: u32, z_lo: f64) -> Result<Self, PartitionError> {
        if n == 0 {
            return Err(PartitionError::NoCells);
        }
        if !(-1.0..1.0).contains(&z_lo) {
            return Err(PartitionError::BadZone(z_lo));
        }
        let counts = Self::ring_counts(n, z_lo);
        Ok(Self::from_counts(&counts, z_lo))
    }

    /// The zone's lower boundary.
    pub fn z_lo(&self) -> f64 {
        self.z_lo
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.n as usize
    }

    /// Always false: a partition has at least one cell.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The rings, from the zenith down.
    pub fn rings(&self) -> &[Ring] {
        &self.rings
    }

    /// Solid angle of every cell, steradians.
    pub fn cell_solid_angle(&self) -> f64 {
        TAU * (1.0 - self.z_lo) / f64::from(self.n)
    }

    /// Cells per ring, from the zenith down: with `z_lo` this defines the partition.
    fn ring_counts(n: u32, z_lo: f64) -> Vec<u32> {
        let whole_sphere = z_lo <= -1.0;
        let caps = if whole_sphere { 2 } else { 1 };
        if n <= caps {
            return vec![1; n as usize];
        }
        let area = TAU * (1.0 - z_lo) / f64::from(n);
        // Polar cap of one cell: 2π(1 − cos θ_c) = A.
        let theta_cap = (1.0 - area / TAU).acos();
        let theta_end = if whole_sphere {
            PI - theta_cap
        } else {
            z_lo.acos()
        };
        let middle = n - caps;
        let ideal_side = area.sqrt();
        let collars = (((theta_end - theta_cap) / ideal_side).round() as u32).max(1);
        let width = (theta_end - theta_cap) / f64::from(collars);
        let mut counts = vec![1u32];
        let mut carry = 0.0;
        let mut assigned = 0u32;
        for j in 0..collars {
            let (t0, t1) = (
                theta_cap + f64::from(j) * width,
                theta_cap + f64::from(j + 1) * width,
            );
            let ideal = TAU * (t0.cos() - t1.cos()) / area;
            let m = if j + 1 == collars {
                middle - assigned
            } else {
                let m = (ideal + carry).round().max(0.0) as u32;
                m.min(middle - assigned)
            };
            carry += ideal - f64::from(m);
            assigned += m;
            if m > 0 {
                counts.push(m);
            }
        }
        if whole_sphere {
            counts.push(1);
        }
        counts
    }

    /// Build the rings from per-ring cell counts (zenith first); boundaries follow from equal area.
    fn from_counts(counts: &[u32], z_lo: f64) -> Self {
        let n: u32 = counts.iter().sum();
        let dz_per_cell = (1.0 - z_lo) / f64::from(n);
        let mut rings = Vec::with_capacity(counts.len());
        let mut above = 0u32;
        for (j, &count) in counts.iter().enumerate() {
            let z_top = 1.0 - f64::from(above) * dz_per_cell;
            let below = above + count;
            let z_bottom = if below == n {
                z_lo
            } else {
                1.0 - f64::from(below) * dz_per_cell
            };
            // Stagger alternate rings by half a segment so that seams do not line up.
            let phi_offset = if j % 2 == 1 {
                0.5 * TAU / f64::from(count)
            } else {
                0.0
            };
            rings.push(Ring {
                z_top,
                z_bottom,
                count,
                first: above,
                phi_offset,
            });
            above = below;
        }
        Self { rings, z_lo, n }
    }

    /// Subdivide every cell into `k × k` equal-area children (`k` bands in `z`, `k` segments in `φ`).
    /// Child `c` of cell `i` lies inside cell `i`; [`Self::cell_of`] on the result refines the parent's.
    /// Returns the finer partition and, for each fine cell, its parent.
    pub fn subdivide(&self, k: u32) -> (Self, Vec<u32>) {
        let k = k.max(1);
        let mut rings = Vec::new();
        let mut parent = Vec::new();
        let mut first = 0u32;
        for ring in &self.rings {
            let dz = (ring.z_top - ring.z_bottom) / f64::from(k);
            for band in 0..k {
                let count = ring.count * k;
                rings.push(Ring {
                    z_top: ring.z_top - f64::from(band) * dz,
                    z_bottom: if band + 1 == k {
                        ring.z_bottom
                    } else {
                        ring.z_top - f64::from(band + 1) * dz
                    },
                    count,
                    first,
                    phi_offset: ring.phi_offset,
                });
                parent.extend((0..count).map(|s| ring.first + s / k));
                first += count;
            }
        }
        (
            Self {
                rings,
                z_lo: self.z_lo,
                n: first,
            },
            parent,
        )
    }

    /// Index of the ring containing height `z` (clamped into the zone).
    fn ring_of_z(&self, z: f64) -> usize {
        let i = self.rings.partition_point(|r| r.z_bottom > z);
        i.min(self.rings.len() - 1)
    }

    /// The cell containing direction `d` (need not be normalized; must be non-zero and finite),
    /// or `None` when `d` lies below the observed zone (or is not finite).
    ///
    /// Cost: a binary search over the rings (≈ 20 at 400 cells) and one `atan2`; no per-cell scan.
    #[inline]
    pub fn cell_of(&self, d: DVec3) -> Option<u32> {
        let len = d.length();
        if !(len.is_finite() && len > 0.0) {
            return None;
        }
        let z = d.z / len;
        if z < self.z_lo {
            return None;
        }
        let ring = &self.rings[self.ring_of_z(z)];
        if ring.count == 1 {
            return Some(ring.first);
        }
        Some(ring.first + Self::segment_of(ring, d.y.atan2(d.x)))
    }

    /// [`Self::cell_of`] for a single-precision direction.
    #[inline]
    pub fn cell_of_f32(&self, d: Vec3) -> Option<u32> {
        self.cell_of(d.as_dvec3())
    }

    fn segment_of(ring: &Ring, phi: f64) -> u32 {
        let t = ((phi - ring.phi_offset) / TAU).rem_euclid(1.0);
        ((t * f64::from(ring.count)) as u32).min(ring.count - 1)
    }

    /// Bounds of cell `i`.
    ///
    /// # Panics
    /// If `i >= self.len()`.
    pub fn bounds(&self, i: u32) -> CellBounds {
        assert!(
            i < self.n,
            "cell {i} out of range (partition has {})",
            self.n
        );
        let r = self.ring_containing_cell(i);
        let ring = &self.rings[r];
        let w = ring.segment_width();
        CellBounds {
            z_top: ring.z_top,
            z_bottom: ring.z_bottom,
            phi_start: ring.phi_offset + f64::from(i - ring.first) * w,
            phi_width: w,
        }
    }

    /// Ring index of cell `i`.
    pub fn ring_containing_cell(&self, i: u32) -> usize {
        self.rings.partition_point(|r| r.first + r.count <= i)
    }

    /// Call `f` on every cell that may intersect the cone of directions within `half_angle` radians of
    /// `axis` (conservative: every cell that intersects it is visited, a few that do not may be too).
    pub fn for_each_cell_in_cone(&self, axis: DVec3, half_angle: f64, mut f: impl FnMut(u32)) {
        let axis = axis.normalize_or_zero();
        if axis == DVec3::ZERO || half_angle >= PI {
            (0..self.n).for_each(f);
            return;
        }
        let theta_a = axis.z.clamp(-1.0, 1.0).acos();
        let phi_a = axis.y.atan2(axis.x);
        let contains_pole = theta_a - half_angle <= 0.0 || theta_a + half_angle >= PI;
        // Away from the poles, the widest azimuth span of a cone is asin(sin α / sin θ_a).
        let dphi = if contains_pole {
            PI
        } else {
            (half_angle.sin() / theta_a.sin()).clamp(-1.0, 1.0).asin()
        };
        let (lo, hi) = (theta_a - half_angle, theta_a + half_angle);
        for ring in &self.rings {
            let (t_top, t_bottom) = (ring.z_top.acos(), ring.z_bottom.acos());
            if t_bottom < lo || t_top > hi {
                continue;
            }
            if ring.count == 1 || dphi >= PI {
                (ring.first..ring.first + ring.count).for_each(&mut f);
                continue;
            }
            let w = ring.segment_width();
            let start = ((phi_a - dphi - ring.phi_offset) / w).floor() as i64;
            let end = ((phi_a + dphi - ring.phi_offset) / w).floor() as i64;
            let m = i64::from(ring.count);
            let span = (end - start + 1).min(m);
            for s in start..start + span {
                f(ring.first + s.rem_euclid(m) as u32);
            }
        }
    }
}
