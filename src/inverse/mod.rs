//! Light from shadows: the light weights recovered from the camera image itself, with no probe
//! (paper §3).
//!
//! A camera pixel `j` that sees a Lambertian surface of the real scene (the ground, a real
//! occluder's proxy) with albedo `ρ_j` records
//!
//! ```text
//! I_j = ρ_j Σ_i T_ji L_i        (eq. 4–5: a_ji = K_d · S_i(p_j))
//! ```
//!
//! with `T_ji` the transport of cell `i` to the pixel's surface point without the virtual object
//! (the bake's `Tˢ`, shadows of the real occluders included) and `L_i` the cell's radiance in camera
//! units — the blend weights themselves. The pixels inside and around the real occluders' shadows
//! tell the cells apart: cell `i` darkens exactly the pixels it is occluded from.
//!
//! [`observe`] picks the pixels and computes `T` once per scene ([`Observation`]); [`ShadowLight`]
//! solves each camera frame for `L ≥ 0` by regularized non-negative least squares
//! ([`nnls`], [`regularize`]):
//!
//! ```text
//! minimize ‖T L − I/ρ‖² + λ² ‖R L‖²   over L ≥ 0,   per colour channel
//! ```
//!
//! `RᵀR = Δ + ε²I`, the graph Laplacian of the dome's neighbouring cells plus a small ridge: cells the
//! shadows cannot tell apart take their neighbours' light instead of an arbitrary split, and `λ` is
//! chosen by generalized cross-validation ([`regularize::Regularizer::gcv`]). The albedo is the scene's (its
//! `material`): a uniform unknown albedo only scales the light, which the composite's shadow ratio
//! does not see and the object's brightness does (set the ground's albedo, or measure a grey card).
//! A textured surface's albedo is fitted from a clip under changing light ([`albedo`]).

pub mod albedo;
mod anderson;
pub mod colour;
pub mod fit;
pub mod near;
pub mod nnls;
pub mod observe;
pub mod regularize;
pub mod solve;
pub mod sun;

pub use observe::{Observation, observe};
pub use solve::{ShadowEstimate, ShadowLight, ShadowSettings};
pub use sun::SunSearch;
