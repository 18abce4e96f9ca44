//! Appearance from point-light samples (paper §4): the object's *harmonic images* `H_lm` — its
//! appearance under each spherical harmonic of the lighting — as finite weighted sums of images
//! taken under a point light at the directions of a sampling theorem, so that
//! `I = Σ_lm L_lm H_lm` relights it under any light with SH coefficients `L_lm`.
//!
//! So far: real spherical harmonics ([`sh`]); the sampling plan ([`plan`]): the light
//! directions and quadrature weights that integrate every product of two harmonics of band
//! below `B` exactly; and the harmonic images of a baked bundle projected from its cell frames,
//! with the probe's SH coefficients from its cell radiances ([`cells`]), as a light model; and a
//! sampled object relit from its harmonic images in the pipeline ([`object`]); a bundle's planes
//! projected on the harmonics as a transport representation of `B²` frames ([`frames`]).

pub mod cells;
pub mod frames;
pub mod object;
pub mod plan;
pub mod samples;
pub mod sh;
pub mod window;

pub use cells::{CellHarmonics, band_limited_weights};
pub use frames::HarmonicFrames;
pub use object::{HarmonicsError, ObjectHarmonics};
pub use plan::{SamplingPlan, fejer_weights};
pub use sh::{harmonic_count, real_sh, sh_index};
pub use window::ShWindow;
