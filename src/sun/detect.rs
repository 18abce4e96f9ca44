//! Finding a sun (or a lamp) in a linear probe frame.

use crate::calib::ProbeCalib;
use crate::env::Sun;
use glam::{DVec3, Vec3};

/// When a bright spot is a source of its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SunRule {
    /// The brightest pixel's luminance over the local sky's (the median of a ring around it) for
    /// a source: below it no source dominates (an overcast sky).
    pub min_contrast: f64,
    /// Pixels whose excess over the sky is under this fraction of the brightest one's are sky.
    pub blob_fraction: f64,
    /// Largest angular radius, degrees, of a source handled on its own: a larger one the dome's
    /// cells resolve (a 400-cell dome's cells are about 7° across, a 6400-cell one's 1.8°).
    pub max_radius_deg: f64,
    /// The ring around the brightest pixel, degrees from it, whose median is the first guess of
    /// the local sky: outside the source (a sun's 0.27°; a lamp a metre away is several degrees).
    pub sky_ring_deg: [f64; 2],
}

impl Default for SunRule {
    fn default() -> Self {
        Self {
            min_contrast: 100.0,
            blob_fraction: 1e-3,
            max_radius_deg: 4.0,
            sky_ring_deg: [3.0, 6.0],
        }
    }
}

impl SunRule {
    /// The rule for a room's lamps seen from a metre or two ([`crate::near::locate_lamps`]): a
    /// lamp stands some 20–100× above the walls round it (a sun 10⁵× above its sky), so the
    /// contrast is 20×, the blob the pixels above 5 % of the peak's excess (10⁻³ would flood the
    /// ceiling), up to 10° in radius, the sky from a ring 11°–16° out.
    pub fn lamps() -> Self {
        Self {
            min_contrast: 20.0,
            blob_fraction: 0.05,
            max_radius_deg: 10.0,
            sky_ring_deg: [11.0, 16.0],
        }
    }
}

/// A source found in a probe frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SunSighting {
    /// The disk: direction (scene frame), angular radius, radiance in the scene camera's units.
    pub sun: Sun,
    /// The probe pixels it covers.
    pub pixels: Vec<u32>,
    /// The local sky those pixels are given instead (probe units).
    pub sky: [f32; 3],
}

/// Per-pixel directions and solid angles of one probe calibration, for finding suns.
#[derive(Debug, Clone)]
pub struct SunDetector {
    width: u32,
    /// Scene-frame unit direction of each pixel's centre (zero: outside the image circle).
    directions: Vec<Vec3>,
    /// Each pixel's solid angle, steradians.
    solid_angles: Vec<f32>,
    scale: [f32; 3],
    rule: SunRule,
}

fn luminance(p: [f32; 3]) -> f64 {
    f64::from(0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2])
}

impl SunDetector {
    /// The tables of `calib`, with `rule`.
    pub fn new(calib: &ProbeCalib, rule: SunRule) -> Self {
        let lens = &calib.lens;
        let (w, h) = (lens.width, lens.height);
        let mut directions = Vec::with_capacity((w * h) as usize);
        let mut solid_angles = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let px = glam::DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let omega = lens.pixel_solid_angle(x, y);
                match lens.unproject(px) {
                    Some(d) if omega > 0.0 => {
                        directions.push((calib.to_scene * d).normalize().as_vec3());
                        solid_angles.push(omega as f32);
                    }
                    _ => {
                        directions.push(Vec3::ZERO);
                        solid_angles.push(0.0);
                    }
                }
            }
        }
        Self {
            width: w,
            directions,
            solid_angles,
            scale: calib.radiometry.scale,
            rule,
        }
    }

    /// Look for a sun in `frame` (linear RGB, interleaved, the calibration's size; non-finite
    /// and negative values are not light). `None`: no source dominates, or the brightest is
    /// larger than [`SunRule::max_radius_deg`].
    ///
    /// The source's pixels are those connected to the brightest whose excess over the sky is at
    /// least [`SunRule::blob_fraction`] of its; the sky is the per-channel median of a ring just
    /// outside them (first around the brightest pixel, [`SunRule::sky_ring_deg`], then around the
    /// blob, from its radius + 1° to twice that + 2°).
    ///
    /// # Panics
    /// If `frame` is not 3 values per pixel of the calibration.
    pub fn detect(&self, frame: &[f32]) -> Option<SunSighting> {
        assert_eq!(
            frame.len(),
            3 * self.directions.len(),
            "a frame of the calibration's size"
        );
        let px = |i: usize| -> [f32; 3] {
            let p = [frame[3 * i], frame[3 * i + 1], frame[3 * i + 2]];
            if p.iter().all(|v| v.is_finite() && *v >= 0.0) {
                p
            } else {
                [0.0; 3]
            }
        };
        let n = self.directions.len();
        let seen = |i: usize| self.solid_angles[i] > 0.0;
        let peak = (0..n)
            .filter(|&i| seen(i))
            .max_by(|&a, &b| luminance(px(a)).total_cmp(&luminance(px(b))))?;
        let peak_y = luminance(px(peak));
        if peak_y <= 0.0 {
            return None;
        }
        // The per-channel median of the pixels between `from` and `to` radians of `centre`,
        // outside `blob`.
        let sky_around = |centre: Vec3, from: f64, to: f64, blob: &[bool]| -> [f32; 3] {
            let (inner, outer) = (from.cos() as f32, to.cos() as f32);
            let ring: Vec<usize> = (0..n)
                .filter(|&i| {
                    let c = self.directions[i].dot(centre);
                    seen(i) && !blob[i] && c < inner && c >= outer
                })
                .collect();
            std::array::from_fn(|c| {
                let mut v: Vec<f32> = ring.iter().map(|&i| px(i)[c]).collect();
                if v.is_empty() {
                    return 0.0;
                }
                v.sort_by(f32::total_cmp);
                v[v.len() / 2]
            })
        };
        let centre = self.directions[peak];
        let [from, to] = self.rule.sky_ring_deg.map(f64::to_radians);
        let sky = sky_around(centre, from, to, &vec![false; n]);
        let sky_y = luminance(sky);
        if peak_y < self.rule.min_contrast * sky_y.max(1e-30) {
            return None;
        }
        // The blob: connected to the peak, standing out of the sky, within twice the largest
        // radius (so that a sky wrongly thresholded cannot flood the frame).
        let floor = self.rule.blob_fraction * (peak_y - sky_y);
        let reach = (2.0 * self.rule.max_radius_deg).to_radians().cos() as f32;
        let w = self.width as usize;
        let mut blob = vec![false; n];
        let mut stack = vec![peak];
        blob[peak] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            let mut next = |j: usize| {
                if !blob[j]
                    && seen(j)
                    && self.directions[j].dot(centre) >= reach
                    && luminance(px(j)) - sky_y > floor
                {
                    blob[j] = true;
                    stack.push(j);
                }
            };
            if x > 0 {
                next(i - 1);
            }
            if x + 1 < w {
                next(i + 1);
            }
            if y > 0 {
                next(i - w);
            }
            if i + w < n {
                next(i + w);
            }
        }
        let pixels: Vec<u32> = (0..n).filter(|&i| blob[i]).map(|i| i as u32).collect();
        // Power, centroid and spread above a sky: `(power, direction, E[θ²])`.
        let measure = |sky: [f32; 3]| -> Option<(DVec3, DVec3, f64)> {
            let excess = |i: usize| -> DVec3 {
                let p = px(i);
                DVec3::new(
                    f64::from((p[0] - sky[0]).max(0.0)),
                    f64::from((p[1] - sky[1]).max(0.0)),
                    f64::from((p[2] - sky[2]).max(0.0)),
                )
            };
            let (mut power, mut moment, mut weight) = (DVec3::ZERO, DVec3::ZERO, 0.0);
            for &i in &pixels {
                let (e, w) = (excess(i as usize), f64::from(self.solid_angles[i as usize]));
                let y = luminance(e.as_vec3().to_array());
                power += e * w;
                moment += self.directions[i as usize].as_dvec3() * (y * w);
                weight += y * w;
            }
            if weight <= 0.0 {
                return None;
            }
            let direction = moment.normalize();
            let mut spread = 0.0;
            for &i in &pixels {
                let e = excess(i as usize);
                let w = f64::from(self.solid_angles[i as usize]);
                let t = self.directions[i as usize]
                    .as_dvec3()
                    .angle_between(direction);
                spread += luminance(e.as_vec3().to_array()) * w * t * t;
            }
            Some((power, direction, spread / weight))
        };
        // A uniform disk of radius a has E[θ²] = a²/2; a pixel's square footprint of side s adds
        // s²/6. The radius is at least half a pixel (what the probe can tell).
        let side = f64::from(self.solid_angles[peak]).sqrt();
        let radius_of = |spread: f64| {
            (2.0 * (spread - side * side / 6.0))
                .max(0.0)
                .sqrt()
                .max(0.5 * side)
        };
        let (_, first, spread) = measure(sky)?;
        let a = radius_of(spread);
        // The sky again, just outside the blob, and the source above it.
        let one = 1f64.to_radians();
        let sky = sky_around(first.as_vec3(), a + one, 2.0 * a + 2.0 * one, &blob);
        let (power, direction, spread) = measure(sky)?;
        let radius = radius_of(spread);
        if radius > self.rule.max_radius_deg.to_radians() {
            return None;
        }
        let disk = Sun {
            direction,
            radius,
            radiance: DVec3::ZERO,
        };
        let s = DVec3::from(self.scale.map(f64::from));
        Some(SunSighting {
            sun: Sun {
                radiance: power / disk.solid_angle() * s,
                ..disk
            },
            pixels,
            sky,
        })
    }

    /// Every source in `frame`, brightest first, at most `max`: [`SunDetector::detect`] again on
    /// what is left after each (a room's lamps). `rest` becomes the frame without them, what the
    /// dome is sampled from (reuse it across frames: no allocation once it has the size).
    pub fn detect_all(&self, frame: &[f32], max: usize, rest: &mut Vec<f32>) -> Vec<SunSighting> {
        rest.clear();
        rest.extend_from_slice(frame);
        let mut found = Vec::new();
        while found.len() < max {
            match self.detect(rest) {
                Some(g) if !g.pixels.is_empty() => {
                    g.remove_from(rest);
                    found.push(g);
                }
                _ => break,
            }
        }
        found
    }
}

impl SunSighting {
    /// Set its pixels in `frame` to its local sky, in place: what the dome is sampled from.
    ///
    /// # Panics
    /// If `frame` is not of the calibration it was found with.
    pub fn remove_from(&self, frame: &mut [f32]) {
        for &i in &self.pixels {
            frame[3 * i as usize..3 * i as usize + 3].copy_from_slice(&self.sky);
        }
    }
}
