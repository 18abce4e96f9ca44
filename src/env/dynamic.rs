//! A sky that changes over time: the demo's day.
//!
//! Over `t ∈ [0, 1]`: the sun climbs from 30° to 48° and swings from azimuth 40° to 140°; around
//! `t = 0.3` a cloud crosses it (its transmission dips to 15 % and the sky brightens a little); from
//! `t = 0.55` to `0.7` the sky clouds over, and it stays overcast (CIE) to the end.

use super::{Environment, ProceduralSky, Sun};
use crate::dome::RingPartition;
use glam::DVec3;

/// A clear sky and an overcast sky, mixed.
#[derive(Debug, Clone, PartialEq)]
pub struct MixedSky {
    /// The clear part (its sun already dimmed by any cloud).
    pub clear: ProceduralSky,
    /// The overcast part.
    pub overcast: ProceduralSky,
    /// Overcast fraction in `[0, 1]`.
    pub overcast_fraction: f64,
}

impl MixedSky {
    /// The demo's day at time `t ∈ [0, 1]` (clamped).
    pub fn day(t: f64) -> Self {
        let t = t.clamp(0.0, 1.0);
        let smooth = |a: f64, b: f64| {
            ((t - a) / (b - a)).clamp(0.0, 1.0).powi(2)
                * (3.0 - 2.0 * ((t - a) / (b - a)).clamp(0.0, 1.0))
        };
        let o = smooth(0.55, 0.7);
        let cloud = 0.85 * (-((t - 0.3) / 0.06).powi(2)).exp();
        let mut clear = ProceduralSky::clear(30.0 + 18.0 * t, 40.0 + 100.0 * t);
        if let Some(sun) = clear.sun.as_mut() {
            sun.radiance *= 1.0 - cloud;
        }
        clear.zenith *= 1.0 + 0.5 * cloud;
        clear.horizon *= 1.0 + 0.5 * cloud;
        let mut overcast = ProceduralSky::overcast();
        overcast.zenith *= 1.6;
        overcast.horizon *= 1.6;
        Self {
            clear,
            overcast,
            overcast_fraction: o,
        }
    }

    /// "sunny" or "overcast".
    pub fn segment(&self) -> &'static str {
        if self.overcast_fraction < 0.5 {
            "sunny"
        } else {
            "overcast"
        }
    }
}

impl Environment for MixedSky {
    fn radiance(&self, d: DVec3) -> DVec3 {
        let o = self.overcast_fraction;
        self.clear.radiance(d) * (1.0 - o) + self.overcast.radiance(d) * o
    }

    fn cell_means(&self, grid: &RingPartition) -> Vec<DVec3> {
        let o = self.overcast_fraction;
        let a = self.clear.cell_means(grid);
        let b = self.overcast.cell_means(grid);
        a.iter()
            .zip(&b)
            .map(|(x, y)| *x * (1.0 - o) + *y * o)
            .collect()
    }

    fn disks(&self) -> Vec<Sun> {
        let o = self.overcast_fraction;
        let scaled = |d: &Sun, k: f64| Sun {
            radiance: d.radiance * k,
            ..*d
        };
        self.clear
            .all_disks()
            .map(|d| scaled(d, 1.0 - o))
            .chain(self.overcast.all_disks().map(|d| scaled(d, o)))
            .collect()
    }

    fn radiance_without_disks(&self, d: DVec3) -> DVec3 {
        let o = self.overcast_fraction;
        self.clear.sky_radiance(d) * (1.0 - o) + self.overcast.sky_radiance(d) * o
    }
}
