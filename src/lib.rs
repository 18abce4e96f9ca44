//! relight: virtual objects in live video, shaded and shadowed by the real, changing light.
//!
//! The method is Sato & Ikeuchi's (section 2.2 of the paper in `shared/seed/`): light is split into
//! `n` area sources (the [`dome`]); offline, the [`bake`] renders reference frames `O_i` (with the
//! virtual object) and `S_i` (without) under each source into a [`bundle`]; live, a light probe gives
//! weights `r_i`, the [`blend`] forms `I_o = Σ r_i O_i` and `I_s = Σ r_i S_i`, and the composite puts
//! `I_o` on object pixels and `C · I_o / I_s` elsewhere.
//!
//! Units: radiance is linear RGB; a dome cell emitting radiance 1 gives reference frames in the same
//! units as the camera's linearized pixels times the probe-to-camera scale.

#![warn(missing_docs)]

#[cfg(feature = "eval")]
pub mod assemble;
pub mod bake;
pub mod blend;
pub mod bounds;
pub mod bundle;
pub mod cache;
pub mod calib;
pub mod color;
pub mod composite;
pub mod config;
pub mod cut;
pub mod demo;
pub mod dome;
pub mod edit;
pub mod env;
#[cfg(feature = "eval")]
pub mod eval;
pub mod fuzz;
pub mod gpu;
pub mod harmonics;
pub mod image_io;
pub mod inverse;
pub mod io;
pub mod lens;
pub mod light;
pub mod near;
pub mod pipeline;
pub mod probe;
pub mod prune;
pub mod rng;
pub mod scene;
pub mod stream;
pub mod sun;
pub mod transport;
