//! Procedural skies: a clear sky with a sun disk, a low sun, a CIE overcast sky, and a lamp-lit room.
//!
//! Names (for `--env` / `--sky`):
//! - `sunny[:ELEV[:AZ]]` — clear sky, sun at elevation `ELEV`° (default 50) and azimuth `AZ`°
//!   (default 30, counter-clockwise from +x);
//! - `sunset[:AZ]` — the sun 8° above the horizon, warmer light;
//! - `overcast` — CIE standard overcast sky, `L(θ) = L_z (1 + 2 cos θ)/3`, no sun;
//! - `room[:AZ]` — dim walls and ceiling lit by two warm lamps: a ceiling pendant 6° across at 65°
//!   elevation and a floor lamp 3° across at 30°, turned by `AZ`° (default 0). The lamps give
//!   about 10× the walls' irradiance on the floor, so they throw clear shadows.
//!
//! Units are relative linear radiance: the clear sky is about 0.3–1 and the sun disk (0.53° across)
//! is bright enough that the sun gives about 4× the sky's irradiance on the ground at 50° elevation,
//! as on a clear day.

use super::{Environment, supersampled_means};
use crate::dome::RingPartition;
use glam::DVec3;

/// Angular radius of the sun, radians (0.265°).
pub const SUN_ANGULAR_RADIUS: f64 = 0.004_625;

/// Samples spread over the sun disk when averaging it into grid cells.
const SUN_SAMPLES: u32 = 4096;

/// A bright uniform disk: the sun, or a lamp seen from afar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sun {
    /// Unit direction of its centre.
    pub direction: DVec3,
    /// Angular radius, radians.
    pub radius: f64,
    /// Radiance of the disk, linear RGB.
    pub radiance: DVec3,
}

impl Sun {
    /// Solid angle of the disk: `2π(1 − cos r)`.
    pub fn solid_angle(&self) -> f64 {
        std::f64::consts::TAU * (1.0 - self.radius.cos())
    }

    /// `side²` directions spread uniformly (in solid angle) over the disk: a stratified grid in
    /// `(cos θ, φ)` around its centre. Each stands for `solid_angle() / side²` of it.
    pub fn disk_samples(&self, side: u32) -> impl Iterator<Item = DVec3> + '_ {
        let up = if self.direction.z.abs() < 0.9 {
            DVec3::Z
        } else {
            DVec3::X
        };
        let t1 = self.direction.cross(up).normalize();
        let t2 = self.direction.cross(t1);
        let cos_r = self.radius.cos();
        let s = f64::from(side);
        (0..side * side).map(move |k| {
            let (a, b) = (f64::from(k / side), f64::from(k % side));
            let cos_t = 1.0 - (a + 0.5) / s * (1.0 - cos_r);
            let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
            let phi = std::f64::consts::TAU * (b + 0.5) / s;
            self.direction * cos_t + (t1 * phi.cos() + t2 * phi.sin()) * sin_t
        })
    }
}

/// A procedural sky. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct ProceduralSky {
    /// The name it was made from.
    pub name: String,
    /// The sun, if any.
    pub sun: Option<Sun>,
    /// Lamps: small bright disks besides the sun.
    pub lamps: Vec<Sun>,
    /// Sky radiance at the zenith.
    pub zenith: DVec3,
    /// Sky radiance at the horizon.
    pub horizon: DVec3,
    /// CIE overcast gradation instead of a clear sky.
    pub overcast: bool,
}

/// A sky name that cannot be parsed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SkyError {
    /// Unknown name.
    #[error(
        "unknown sky {0:?}: expected sunny[:ELEV[:AZ]], sunset[:AZ], overcast, room[:AZ], or a lat-long .exr file"
    )]
    Unknown(String),
    /// A bad number.
    #[error("sky {name:?}: {why}")]
    BadParameter {
        /// The name.
        name: String,
        /// What is wrong.
        why: String,
    },
}

/// Unit direction at elevation `elev` and azimuth `az` (degrees, azimuth from +x towards +y).
pub fn direction_from_degrees(elev: f64, az: f64) -> DVec3 {
    let (e, a) = (elev.to_radians(), az.to_radians());
    DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
}

impl ProceduralSky {
    /// A clear sky with the sun at `elev`, `az` degrees.
    pub fn clear(elev: f64, az: f64) -> Self {
        let low = (1.0 - (elev / 30.0).clamp(0.0, 1.0)).powi(2);
        // Sun radiance so that its normal irradiance is ≈ 6 (the clear sky's horizontal irradiance ≈ 1.5).
        let sun_color = DVec3::new(1.0, 0.95 - 0.35 * low, 0.88 - 0.6 * low);
        let omega = std::f64::consts::TAU * (1.0 - SUN_ANGULAR_RADIUS.cos());
        Self {
            name: format!("sunny:{elev}:{az}"),
            sun: Some(Sun {
                direction: direction_from_degrees(elev, az),
                radius: SUN_ANGULAR_RADIUS,
                radiance: sun_color * (6.0 / omega) * (1.0 - 0.5 * low),
            }),
            lamps: Vec::new(),
            zenith: DVec3::new(0.18, 0.32, 0.7),
            horizon: DVec3::new(0.55, 0.6, 0.7)
                * (1.0 + 0.6 * low)
                * DVec3::new(1.0, 0.9, 0.8).lerp(DVec3::ONE, 1.0 - low),
            overcast: false,
        }
    }

    /// The CIE overcast sky, zenith radiance 1.
    pub fn overcast() -> Self {
        Self {
            name: "overcast".into(),
            sun: None,
            lamps: Vec::new(),
            zenith: DVec3::new(0.95, 0.97, 1.0),
            horizon: DVec3::new(0.95, 0.97, 1.0) / 3.0,
            overcast: true,
        }
    }

    /// A room lit by two lamps, turned by `az` degrees about the vertical. See the module docs.
    pub fn room(az: f64) -> Self {
        let warm = DVec3::new(1.0, 0.78, 0.52);
        // A lamp of angular radius `r`° whose normal irradiance is `e`: radiance e / Ω.
        let lamp = |elev: f64, a: f64, r: f64, e: f64| {
            let radius = r.to_radians();
            let omega = std::f64::consts::TAU * (1.0 - radius.cos());
            Sun {
                direction: direction_from_degrees(elev, a + az),
                radius,
                radiance: warm * (e / omega),
            }
        };
        Self {
            name: format!("room:{az}"),
            sun: None,
            lamps: vec![lamp(65.0, 100.0, 3.0, 1.2), lamp(30.0, 230.0, 1.5, 0.8)],
            zenith: DVec3::new(0.055, 0.05, 0.045),
            horizon: DVec3::new(0.075, 0.065, 0.05),
            overcast: false,
        }
    }

    /// Parse a sky name. See the module docs.
    ///
    /// # Errors
    /// [`SkyError`] for an unknown name or a parameter out of range.
    pub fn parse(name: &str) -> Result<Self, SkyError> {
        let mut parts = name.split(':');
        let kind = parts.next().unwrap_or_default().to_ascii_lowercase();
        let nums: Vec<&str> = parts.collect();
        let num = |i: usize, default: f64| -> Result<f64, SkyError> {
            match nums.get(i) {
                None => Ok(default),
                Some(s) => s
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| SkyError::BadParameter {
                        name: name.into(),
                        why: format!("{s:?} is not a number"),
                    }),
            }
        };
        let too_many = |max: usize| {
            if nums.len() > max {
                Err(SkyError::BadParameter {
                    name: name.into(),
                    why: format!("takes at most {max} parameters, got {}", nums.len()),
                })
            } else {
                Ok(())
            }
        };
        match kind.as_str() {
            "sunny" => {
                too_many(2)?;
                let elev = num(0, 50.0)?;
                if !(0.0..=90.0).contains(&elev) {
                    return Err(SkyError::BadParameter {
                        name: name.into(),
                        why: format!("sun elevation must be within 0..=90 degrees, got {elev}"),
                    });
                }
                Ok(Self::clear(elev, num(1, 30.0)?))
            }
            "sunset" => {
                too_many(1)?;
                let mut s = Self::clear(8.0, num(0, 200.0)?);
                s.name = name.into();
                Ok(s)
            }
            "overcast" => {
                too_many(0)?;
                Ok(Self::overcast())
            }
            "room" => {
                too_many(1)?;
                Ok(Self::room(num(0, 0.0)?))
            }
            _ => Err(SkyError::Unknown(name.into())),
        }
    }

    /// The sun and the lamps.
    pub fn all_disks(&self) -> impl Iterator<Item = &Sun> {
        self.sun.iter().chain(&self.lamps)
    }

    /// Radiance of the sky alone, without the sun disk or the lamps.
    pub fn sky_radiance(&self, d: DVec3) -> DVec3 {
        let z = d.z;
        if z < 0.0 {
            return DVec3::ZERO;
        }
        if self.overcast {
            return self.zenith * (1.0 + 2.0 * z) / 3.0;
        }
        let base = self.horizon.lerp(self.zenith, z.sqrt());
        match self.sun {
            // A soft circumsolar glow, so the sky is brighter around the sun.
            Some(sun) => {
                let cos_g = d.dot(sun.direction).clamp(-1.0, 1.0);
                let glow = 0.6 * (-(cos_g.acos()) / 0.25).exp();
                base + sun.radiance.normalize() * glow
            }
            None => base,
        }
    }
}

impl Environment for ProceduralSky {
    fn radiance(&self, d: DVec3) -> DVec3 {
        let d = d.normalize();
        let mut l = self.sky_radiance(d);
        for disk in self.all_disks() {
            if d.dot(disk.direction) >= disk.radius.cos() {
                l += disk.radiance;
            }
        }
        l
    }

    fn disks(&self) -> Vec<Sun> {
        self.all_disks().copied().collect()
    }

    fn radiance_without_disks(&self, d: DVec3) -> DVec3 {
        self.sky_radiance(d)
    }

    /// Sky averaged on 4×4 samples per cell, plus the sun and lamp disks spread exactly over the
    /// cells they cover (their energy, radiance × solid angle, is kept to rounding).
    fn cell_means(&self, grid: &RingPartition) -> Vec<DVec3> {
        struct SkyOnly<'a>(&'a ProceduralSky);
        impl Environment for SkyOnly<'_> {
            fn radiance(&self, d: DVec3) -> DVec3 {
                self.0.sky_radiance(d)
            }
        }
        let mut means = supersampled_means(&SkyOnly(self), grid, 4);
        for sun in self.all_disks() {
            let side = f64::from(SUN_SAMPLES).sqrt() as u32;
            let per_sample = sun.radiance * (sun.solid_angle() / f64::from(side * side))
                / grid.cell_solid_angle();
            for d in sun.disk_samples(side) {
                if let Some(i) = grid.cell_of(d) {
                    means[i as usize] += per_sample;
                }
            }
        }
        means
    }
}
