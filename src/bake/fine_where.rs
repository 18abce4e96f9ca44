//! Where a nested bake keeps its fine level: the parts of the sky a small bright source can be in.
//!
//! A fine level pays off only where a sun or a lamp can be; elsewhere the light is smooth and the
//! coarse cell is as good (`relight bench trade`). `[bake] fine_where` lists regions:
//!
//! ```toml
//! fine_where = [
//!   # The band a sun crosses over a year at latitude 48° (declinations within ±23.44°).
//!   { sun-path = { latitude-deg = 48.0, north-azimuth-deg = 90.0 } },
//!   # A lamp: directions within 4° of it.
//!   { toward = { direction = [0.1, 0.4, 0.9], within-deg = 4.0 } },
//! ]
//! ```
//!
//! A coarse cell is refined when one of its children comes within that child's own angular radius
//! of a region — so a source anywhere in a region lies in a refined cell.

use crate::dome::NestedDome;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// One region of directions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum FineRegion {
    /// The band of the sky a sun crosses: declinations within `declination_deg` at
    /// `latitude_deg`, the north being at `north_azimuth_deg` (degrees counter-clockwise from +x).
    SunPath {
        /// Latitude, degrees (negative south).
        #[serde(rename = "latitude-deg")]
        latitude_deg: f64,
        /// Azimuth of north in the scene frame. Default 90° (+y).
        #[serde(rename = "north-azimuth-deg", default = "FineRegion::default_north")]
        north_azimuth_deg: f64,
        /// Declination range. Default a whole year, ±23.44°.
        #[serde(
            rename = "declination-deg",
            default = "FineRegion::default_declination"
        )]
        declination_deg: [f64; 2],
    },
    /// Directions within `within_deg` of `direction` (a lamp, a window).
    Toward {
        /// Direction in the scene frame (need not be unit).
        direction: [f64; 3],
        /// Angular radius, degrees.
        #[serde(rename = "within-deg")]
        within_deg: f64,
    },
}

impl FineRegion {
    fn default_north() -> f64 {
        90.0
    }

    fn default_declination() -> [f64; 2] {
        [-23.44, 23.44]
    }

    /// Angular distance, radians, from unit direction `d` to the region (0 inside).
    pub fn distance(&self, d: DVec3) -> f64 {
        match self {
            FineRegion::SunPath {
                latitude_deg,
                north_azimuth_deg,
                declination_deg,
            } => {
                let (lat, az) = (latitude_deg.to_radians(), north_azimuth_deg.to_radians());
                let north = DVec3::new(az.cos(), az.sin(), 0.0);
                let pole = north * lat.cos() + DVec3::Z * lat.sin();
                // Declination is a latitude on the celestial sphere: the distance to the band is
                // along a meridian.
                let dec = d.dot(pole).clamp(-1.0, 1.0).asin();
                let (lo, hi) = (
                    declination_deg[0].min(declination_deg[1]).to_radians(),
                    declination_deg[0].max(declination_deg[1]).to_radians(),
                );
                (lo - dec).max(dec - hi).max(0.0)
            }
            FineRegion::Toward {
                direction,
                within_deg,
            } => {
                let axis = DVec3::from_array(*direction).normalize_or(DVec3::Z);
                (d.dot(axis).clamp(-1.0, 1.0).acos() - within_deg.to_radians()).max(0.0)
            }
        }
    }

    /// Whether the region's numbers make sense, as an error message naming the bad value.
    ///
    /// # Errors
    /// A description of the value at fault.
    pub fn check(&self) -> Result<(), String> {
        match self {
            FineRegion::SunPath {
                latitude_deg,
                declination_deg,
                north_azimuth_deg,
            } => {
                if !(-90.0..=90.0).contains(latitude_deg) {
                    return Err(format!(
                        "sun-path latitude-deg {latitude_deg}: expected -90..=90"
                    ));
                }
                if !north_azimuth_deg.is_finite()
                    || declination_deg.iter().any(|d| !(-90.0..=90.0).contains(d))
                {
                    return Err(format!(
                        "sun-path declination-deg {declination_deg:?} / north-azimuth-deg \
                         {north_azimuth_deg}: expected declinations within -90..=90"
                    ));
                }
                Ok(())
            }
            FineRegion::Toward {
                direction,
                within_deg,
            } => {
                let v = DVec3::from_array(*direction);
                if !v.is_finite() || v.length() == 0.0 {
                    return Err(format!(
                        "toward direction {direction:?}: expected a non-zero vector"
                    ));
                }
                if !(0.0..=180.0).contains(within_deg) {
                    return Err(format!("toward within-deg {within_deg}: expected 0..=180"));
                }
                Ok(())
            }
        }
    }
}

/// Which coarse cells of `nested` keep their fine level under `regions` (all of them when there
/// are no regions).
pub fn refined_cells(nested: &NestedDome, regions: &[FineRegion]) -> Vec<bool> {
    let coarse = nested.coarse().len();
    if regions.is_empty() {
        return vec![true; coarse];
    }
    let fine = nested.fine();
    (0..coarse as u32)
        .map(|c| {
            nested.children(c).iter().any(|&f| {
                let b = &fine.cells()[f as usize].bounds;
                let centre = b.centre();
                // The child's angular radius: its farthest corner or edge midpoint.
                let radius = [0.0, 0.5, 1.0]
                    .iter()
                    .flat_map(|&u| [0.0, 0.5, 1.0].map(move |v| (u, v)))
                    .map(|(u, v)| centre.dot(b.direction(u, v)).clamp(-1.0, 1.0).acos())
                    .fold(0.0f64, f64::max);
                regions.iter().any(|r| r.distance(centre) <= radius)
            })
        })
        .collect()
}
