//! Near light (paper §2.1): area sources at a finite distance — a room's lamps, a lit wall —
//! beside the dome's distant cells.
//!
//! A distant source is a direction: its light is the same at every point of the scene. A near
//! one is a surface: the light it sends to a point `p` with normal `n` depends on where `p` is,
//! through the directions and the inverse square of the distances to the source's points `q`
//! (normal `n_q`, `ω = (q − p)/r`, `r = |q − p|`):
//!
//! ```text
//! T(p) = (1/π) ∫_patch V(p, q) max(0, n·ω) |n_q·ω| / r² dA_q        (dω = |n_q·ω| dA_q / r²)
//! ```
//!
//! the transport of a [`Patch`] of unit radiance, in the bake's convention (a Lambertian point of
//! albedo `ρ` under patches of radiance `L_i` has radiance `ρ Σ_i L_i T_i`, as under cells).
//! Patches are triangles — the faces of a room mesh, whose winding a reconstruction does not
//! know — and emit from both faces (`|n_q·ω|`).
//!
//! Two estimators, which share nothing but the geometry:
//! - [`polygon`]: the exact unoccluded integral by Lambert's contour formula (the polygon clipped
//!   to the point's hemisphere); with [`Patch::subdivided`], the truth renderer's: sub-triangles
//!   each exact, shadowed by the visibility of their centroid.
//! - [`Patch::transport`]: the bake's, stratified samples over the patch's area, each traced;
//!   [`NearFrames`] holds it for every pixel of a bundle's region, added to the blend's sums
//!   beside the dome's cells as a sun's disk is.
//!
//! [`RadianceMap`] gives each patch its radiance from a probe frame: the probe's pixels that see
//! it from where the probe stands. [`locate_lamps`] finds a room's lamps in space from two probe
//! views ([`triangulate`]).
//!
//! A pipeline's `[near]` section ([`NearSpec`]) puts a room's mesh ([`Room`], an OBJ file) in
//! `relight run` and `relight still`: [`NearLight`] per lighting update.

pub mod frames;
pub mod live;
pub mod map;
pub mod patch;
pub mod polygon;
pub mod room;
pub mod stereo;
pub mod triangulate;

pub use frames::NearFrames;
pub use live::{FramesFrom, NearLight, NearModel, NearSpec, NearTrace, near_light};
pub use map::{RadianceMap, first_patch};
pub use patch::{NearTransport, Patch};
pub use polygon::{clip_to_hemisphere, projected_solid_angle};
pub use room::{LAMP_FACTOR, MAX_PATCHES, Room, RoomError};
pub use stereo::{
    Corner, RoomPoint, StereoError, StereoReport, StereoSettings, View, mesh_from_points,
    room_points,
};
pub use triangulate::{LampFix, LocateError, locate_lamps, triangulate};
