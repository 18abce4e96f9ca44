//! The sun as its own source (issue 13): a small bright source that even a fine cell blurs is
//! taken out of the dome's weights and rendered as an explicit disk.
//!
//! A 0.53° sun in a 1.8° fine cell becomes that cell's uniform light: its shadow is the cell's
//! penumbra, not the sun's, and the bake's few strata per cell speckle it. Instead:
//!
//! 1. [`SunDetector`] finds, in each probe frame, a source that dominates its surroundings and is
//!    smaller than a few degrees: its direction (luminance centroid), its angular radius (from
//!    the blob's second moment, the pixel's own spread taken out) and its disk radiance (the
//!    blob's power above the local sky, over the disk's solid angle); the frame with those pixels
//!    set to the local sky goes to the dome.
//! 2. [`SunFrames`] are the transport of that disk for every pixel of the bundle's region, with
//!    and without the object (`O_sun`, `S_sun`): traced for the measured direction and size, at a
//!    low rate (the sun moves 0.25° a minute), once per position.
//! 3. Per lighting update the disk's radiance is the frames' weight:
//!    `I = Σ r_i T_i + L_sun T_sun`, at the full lighting rate (a cloud dims it at once).
//!
//! With a bundle of interreflection frames (`[bake] bounces`) the disk also brings its bounced
//! light, from the frames of the cells under it ([`SunBounce`]).
//!
//! `relight bench trade` measures it (methods `sun`, `cut+sun`); `[run] sun` runs it live
//! ([`SunLight`], [`SunSettings`]). The same sun calibrates the probe's azimuth against a real
//! occluder's shadow in the camera frame ([`fit_probe_azimuth`], `relight calib probe`).

mod bounced;
mod detect;
mod frames;
mod live;
mod orient;
mod region_hits;

pub use bounced::SunBounce;
pub use detect::{SunDetector, SunRule, SunSighting};
pub use frames::{SunFrames, unshadowed_at};
pub use live::{SunLight, SunSettings, SunTracer};
pub use orient::{AzimuthFit, OrientError, fit_probe_azimuth};
pub use region_hits::RegionHits;
