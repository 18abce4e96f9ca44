//! Light from shadows with a room's near sources (paper §3 with §2.1's map): each patch of the
//! room an unknown of the solve beside the dome's cells.
//!
//! An observed pixel `j` on a surface of albedo `ρ_j` has radiance
//! `ρ_j (Σ_i T_ji L_i + Σ_k P_jk L_k)`: the cells' transport `T` as ever, and per patch `k` its
//! transport to the pixel's surface point through the real scene (`P_jk`, [`Patch::transport`]
//! without the virtual object, on the bake's area strata). The patches' columns are traced once
//! per run ([`ShadowLight::near_columns`]), summed over each group of patches that share one
//! radiance (the triangles of a lamp or of a wall: the room's objects, [`crate::near::Room::groups`]),
//! and the solve is the cells' NNLS with them as extra sources
//! ([`ShadowLight::estimate_with_near`]): the estimate's `extra_radiance` holds each group's
//! radiance. The patches have no smoothness prior (a lamp is not its neighbours' mean);
//! where the shadows do not tell a patch from the cells in its direction, the solve splits the
//! light between them, and the composite only needs their sum's effect.

use super::ShadowLight;
use super::solve::SourceColumn;
use crate::inverse::ShadowEstimate;
use crate::near::Patch;
use crate::scene::Scene;
use nalgebra::DVector;
use rayon::prelude::*;

/// The patches' columns at a solver's observed pixels.
#[derive(Debug, Clone)]
pub struct NearColumns(pub(super) Vec<SourceColumn>);

impl NearColumns {
    /// How many patches.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl ShadowLight {
    /// Each group of `patches`' transport (the sum of its patches': one radiance for a lamp's
    /// triangles, or a wall's) to every observed pixel's surface point through `scene`'s real
    /// occluders, on `side²` area strata (the same column for the three channels: direct light).
    /// `groups` holds indices into `patches` ([`crate::near::Room::groups`]).
    pub fn near_columns(
        &self,
        scene: &Scene,
        patches: &[Patch],
        groups: &[Vec<usize>],
        side: u32,
    ) -> NearColumns {
        let points = &self.observation().points;
        NearColumns(
            groups
                .par_iter()
                .map(|g| {
                    let col: Vec<f64> = points
                        .iter()
                        .enumerate()
                        .map(|(j, pt)| {
                            g.iter()
                                .map(|&k| {
                                    patches[k]
                                        .transport(scene, pt, side, (k as u64, j as u64), false)
                                        .without_object
                                })
                                .sum()
                        })
                        .collect();
                    let v = DVector::from_vec(col);
                    SourceColumn([v.clone(), v.clone(), v])
                })
                .collect(),
        )
    }

    /// This solver with the groups of `near` beside the cells in every [`ShadowLight::estimate`]
    /// (its `extra_radiance` each group's radiance).
    pub fn with_near(mut self, near: NearColumns) -> Self {
        self.near = Some(near.0);
        self
    }

    /// [`ShadowLight::estimate`] with the groups of `near` beside the cells: `extra_radiance`
    /// holds each group's radiance (camera units), in order.
    ///
    /// # Panics
    /// If `linear` is not of the observation's size.
    pub fn estimate_with_near(
        &mut self,
        linear: &[[f32; 3]],
        near: &NearColumns,
    ) -> ShadowEstimate {
        self.estimate_with(linear, &near.0)
    }
}

/// `obs` with the transport of every cell that `patches` hide zeroed: seen from the mean of the
/// observed points, a cell whose centre direction meets a patch is behind the room (its light is
/// the room's, solved as the patches'); the ridge then holds it at 0. A room with a window leaves
/// the cells seen through it. Returns how many cells were hidden.
pub fn hide_cells_behind(
    obs: &mut super::Observation,
    dome: &crate::dome::Dome,
    patches: &[Patch],
) -> usize {
    let n = obs.points.len().max(1) as f64;
    let centre = obs
        .points
        .iter()
        .map(|p| p.position.as_dvec3())
        .sum::<glam::DVec3>()
        / n;
    let mut hidden = 0;
    for (i, cell) in dome.cells().iter().enumerate() {
        let d = cell.centre.as_dvec3().normalize();
        if crate::near::first_patch(patches, centre, d).is_none() {
            continue;
        }
        hidden += 1;
        obs.transport.column_mut(i).fill(0.0);
        if let Some(b) = obs.bounced.as_deref_mut() {
            for m in b.iter_mut() {
                m.column_mut(i).fill(0.0);
            }
        }
    }
    hidden
}
