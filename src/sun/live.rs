//! The sun in a running pipeline: found in every probe frame, its frames traced at a low rate.
//!
//! Each lighting update finds the sources in the probe ([`SunDetector::detect_all`]) and blends
//! the dome from the frame without them, plus every source's frames weighted by its radiance
//! measured now. The frames are traced again only when a source moved by more than
//! [`SunSettings::retrace_deg`] or changed size, or the sources are not the ones traced:
//!
//! - **live**: by a background stage ([`SunTracer`] on its own thread); until its frames arrive
//!   the update uses the last ones if they are for as many sources (the sun moves 0.25° a minute,
//!   a trace takes seconds), else the dome alone takes the whole probe;
//! - **lossless**: at once, on the updating thread, so that a replay is deterministic.

use super::{SunDetector, SunFrames};
use crate::bundle::Bundle;
use crate::env::Sun;
use crate::scene::{Camera, Scene};
use serde::{Deserialize, Serialize};

/// `[run] sun = { retrace-deg = 0.1, side = 16 }`: the sun (and lamps) as sources of their own.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct SunSettings {
    /// Trace a source's frames again once it has moved this many degrees (or its radius changed
    /// by a tenth). Default 0.1° (24 s of the sun's motion).
    #[serde(default = "SunSettings::default_retrace")]
    pub retrace_deg: f64,
    /// Directions per side of the disk (side² per pixel). Default 16.
    #[serde(default = "SunSettings::default_side")]
    pub side: u32,
    /// Most sources taken out of the dome. Default 8.
    #[serde(default = "SunSettings::default_max")]
    pub max_sources: usize,
}

impl SunSettings {
    fn default_retrace() -> f64 {
        0.1
    }
    fn default_side() -> u32 {
        16
    }
    fn default_max() -> usize {
        8
    }

    /// Whether the settings can be used.
    ///
    /// # Errors
    /// A message naming the value and what was expected.
    pub fn check(&self) -> Result<(), String> {
        if !(self.retrace_deg.is_finite() && self.retrace_deg > 0.0) {
            return Err(format!(
                "[run] sun retrace-deg = {}: expected a positive number of degrees",
                self.retrace_deg
            ));
        }
        if !(1..=64).contains(&self.side) {
            return Err(format!(
                "[run] sun side = {}: expected 1..=64 directions per side of the disk",
                self.side
            ));
        }
        if self.max_sources == 0 {
            return Err("[run] sun max-sources = 0: expected at least 1".into());
        }
        Ok(())
    }
}

impl Default for SunSettings {
    fn default() -> Self {
        Self {
            retrace_deg: Self::default_retrace(),
            side: Self::default_side(),
            max_sources: Self::default_max(),
        }
    }
}

/// What tracing a disk's frames needs: the scene as the camera sees it, and the bundle's region.
#[derive(Clone, Copy)]
pub struct SunTracer<'a> {
    /// The camera.
    pub camera: &'a Camera,
    /// The scene model.
    pub scene: &'a Scene,
    /// The bundle whose region the frames cover.
    pub bundle: &'a Bundle,
    /// Directions per side of each disk.
    pub side: u32,
}

impl SunTracer<'_> {
    /// Frames for each disk, in order.
    pub fn trace(&self, disks: &[Sun]) -> Vec<SunFrames> {
        disks
            .iter()
            .map(|d| SunFrames::render(self.camera, self.scene, self.bundle, d, self.side))
            .collect()
    }
}

/// The sun light of a run: the detector, the tracer and the settings.
pub struct SunLight<'a> {
    /// Finds the sources in a probe frame.
    pub detector: SunDetector,
    /// Traces their frames.
    pub tracer: SunTracer<'a>,
    /// The `[run] sun` settings.
    pub settings: SunSettings,
}

impl SunLight<'_> {
    /// Whether `frames` serve `found` without a new trace: as many, each found source within
    /// `retrace_deg` of one, and of about its size (a tenth).
    pub fn fresh(&self, frames: &[SunFrames], found: &[Sun]) -> bool {
        frames.len() == found.len()
            && assign(frames, found, self.settings.retrace_deg.to_radians(), 0.1)
                .iter()
                .all(Option::is_some)
    }

    /// Which frames each found source is blended with meanwhile: the nearest not yet taken,
    /// within [`SunLight::stale_limit_deg`] and a quarter of its size; `None`: none close
    /// enough (the source stays in the dome until its frames are traced).
    pub fn usable(&self, frames: &[SunFrames], found: &[Sun]) -> Vec<Option<usize>> {
        assign(frames, found, self.stale_limit_deg().to_radians(), 0.25)
    }

    /// How far a source may be from the frames it is blended with while new ones are traced:
    /// ten times `retrace_deg`, at least 1°.
    pub fn stale_limit_deg(&self) -> f64 {
        (10.0 * self.settings.retrace_deg).max(1.0)
    }
}

/// Per found source, the nearest frames within `limit` radians and `size` relative radius, each
/// frames used once (brightest source first: `found` is in detection order).
fn assign(frames: &[SunFrames], found: &[Sun], limit: f64, size: f64) -> Vec<Option<usize>> {
    let mut taken = vec![false; frames.len()];
    found
        .iter()
        .map(|s| {
            let (k, _) = frames
                .iter()
                .enumerate()
                .filter(|(k, f)| {
                    !taken[*k]
                        && f.disk.direction.angle_between(s.direction) <= limit
                        && (f.disk.radius / s.radius - 1.0).abs() <= size
                })
                .min_by(|a, b| {
                    a.1.disk
                        .direction
                        .angle_between(s.direction)
                        .total_cmp(&b.1.disk.direction.angle_between(s.direction))
                })?;
            taken[k] = true;
            Some(k)
        })
        .collect()
}
