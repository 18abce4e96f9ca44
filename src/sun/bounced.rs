//! A disk source's light bounced off the scene, from a bundle of interreflection frames
//! (`[bake] bounces`).
//!
//! [`SunFrames`](super::SunFrames) trace a disk's *direct* light. With bounces the cells' frames
//! hold, for uniform light over cell `c`, direct and bounced transport `F_c = T⁰_c + I_c` (RGB:
//! light off the red ring is red). Taking the sun out of the dome's weights takes its bounced light
//! with it, unless the disk brings its own. Bounced light has passed through a diffuse reflection
//! and varies slowly with the light's direction, so the disk's bounced transport is that of the
//! cells under it, each in proportion to the disk's solid angle in it:
//!
//! ```text
//! I_sun ≈ Σ_c α_c (F_c − T⁰_c),   α_c = |D ∩ c| / |c|   (|D ∩ c| from the disk's samples)
//! ```
//!
//! (over a nested bundle `F_c − T⁰_c` is coarse cell `c`'s bounce source, and with a bounce basis
//! `Σ_j U_cj V_j`, so the disk reads basis frame `j` at `Σ_c α_c U_cj`).
//!
//! `T⁰_c` is the bake's own direct transport, computed again with the bundle's seed and strata
//! ([`point_transport`] is deterministic), so `F_c − T⁰_c` is the bake's bounced light to the f16
//! rounding of the planes; where the bake dropped a faint `D` plane
//! ([`crate::bake::FAINT_SHADOW`]) the difference is off by at most that fraction of `Tˢ`. The
//! approximation is the cell's resolution of the bounced light only: the disk's direct light and
//! shadow stay its own. `tests/bounce.rs` measures it against the path-traced truth.

use super::region_hits::RegionHits;
use crate::bundle::{Bundle, PlaneSet};
use crate::env::Sun;
use crate::scene::{Scene, SurfacePoint};
use crate::transport::{TransportSampling, cosine_integrals, point_transport};
use glam::DVec3;
use rayon::prelude::*;

/// A disk's bounced transport over a bundle's region (RGB), in the bundle's storage order.
#[derive(Debug, Clone, PartialEq)]
pub struct SunBounce {
    /// `I°_sun` of each object pixel.
    pub object: Vec<[f32; 3]>,
    /// `Iˢ_sun` of each influence pixel.
    pub unshadowed: Vec<[f32; 3]>,
    /// `Iˢ_sun − I°_sun` of each influence pixel (negative where the object lights the floor).
    pub shadow: Vec<[f32; 3]>,
}

impl SunBounce {
    /// The disk's bounced transport from `bundle`'s frames, on `side²` samples of the disk to
    /// share it among cells, at the region's surface points `hits`; `None` for a bundle of direct
    /// light (one plane per cell) or a disk outside the dome. Over a nested bundle the cells are
    /// the coarse ones and `F_c − T⁰_c` is read directly from their bounce sources
    /// ([`Bundle::bounce_sources`]).
    pub(super) fn from_bundle(
        scene: &Scene,
        bundle: &Bundle,
        disk: &Sun,
        side: u32,
        hits: &RegionHits,
    ) -> Option<Self> {
        // A nested bundle's bounced light lies in sources of its own (one per coarse cell): no
        // direct light to take out of them.
        let bounce_sources = bundle.bounce_sources();
        if bundle.channels() != 3 || (bundle.nested().is_some() && bounce_sources.is_none()) {
            return None;
        }
        let first = bounce_sources.as_ref().map_or(0, |r| r.start);
        let spec = TransportSampling::from_record(&bundle.meta().bake)?;
        let dome = bundle.dome();
        // α_c: the disk's solid angle in each cell over the cell's.
        let samples: Vec<DVec3> = disk.disk_samples(side.max(1)).collect();
        let mut count = vec![0u32; dome.len()];
        for d in &samples {
            if let Some(c) = dome.cell_of_f64(*d) {
                count[c as usize] += 1;
            }
        }
        let per_sample = disk.solid_angle() / samples.len() as f64;
        let alpha: Vec<(usize, f64)> = count
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(c, &n)| (c, per_sample * f64::from(n) / dome.cells()[c].solid_angle))
            .collect();
        if alpha.is_empty() {
            return None;
        }
        // The bounce sources the disk's bounced light is read from, with their weights: its cells'
        // (α_c), or with a bounce basis the basis frames at Σ_c α_c U_cj.
        let reads: Vec<(usize, f64)> = match bundle.bounce_basis() {
            None => alpha.clone(),
            Some(b) => b
                .mix
                .chunks_exact(dome.len())
                .enumerate()
                .map(|(j, row)| (j, alpha.iter().map(|&(c, a)| a * f64::from(row[c])).sum()))
                .collect(),
        };
        // The direct transport of those cells as the bake made it: with a penumbra pass a cell's
        // estimate depends on its neighbours' first pass, so they are computed too.
        let mut only = vec![false; dome.len()];
        for &(c, _) in &alpha {
            only[c] = true;
            if spec.penumbra_strata.is_some() {
                for &j in &dome.cells()[c].neighbours {
                    only[j as usize] = true;
                }
            }
        }
        let ground = cosine_integrals(dome, DVec3::Z);
        // (Σ α_c T°⁰_c, Σ α_c Tˢ⁰_c) at a pixel.
        let direct = |(&pixel, hit): (&u32, &Option<SurfacePoint>)| -> (f64, f64) {
            let Some(hit) = hit.as_ref().filter(|_| bounce_sources.is_none()) else {
                return (0.0, 0.0);
            };
            let t = point_transport(
                scene,
                dome,
                &ground,
                hit,
                (spec.strata, spec.penumbra_strata),
                spec.seed,
                u64::from(pixel),
                Some(&only),
            );
            alpha.iter().fold((0.0, 0.0), |(o, s), &(c, a)| {
                (
                    o + a * f64::from(t.with_object[c]),
                    s + a * f64::from(t.without_object[c]),
                )
            })
        };
        // Σ α_c F_c of one set, storage order.
        let frames = |set: PlaneSet| -> Vec<DVec3> {
            let layout = bundle.set_layout(set);
            let mut out = vec![DVec3::ZERO; layout.len()];
            for (t, tile) in layout.tiles.iter().enumerate() {
                for &(c, a) in &reads {
                    let [r, g, b] = [0, 1, 2].map(|ch| bundle.plane(set, t, 3 * (first + c) + ch));
                    for (j, k) in tile.clone().enumerate() {
                        let f = DVec3::new(
                            f64::from(r.get(j)),
                            f64::from(g.get(j)),
                            f64::from(b.get(j)),
                        );
                        out[k] += a * f;
                    }
                }
            }
            out
        };
        let region = bundle.region();
        let object_direct: Vec<(f64, f64)> = region
            .object
            .pixels
            .par_iter()
            .zip(&hits.object)
            .map(direct)
            .collect();
        let influence_direct: Vec<(f64, f64)> = region
            .influence
            .pixels
            .par_iter()
            .zip(&hits.influence)
            .map(direct)
            .collect();
        let less = |f: DVec3, d: f64| (f - DVec3::splat(d)).as_vec3().to_array();
        Some(Self {
            object: frames(PlaneSet::Object)
                .into_iter()
                .zip(&object_direct)
                .map(|(f, d)| less(f, d.0))
                .collect(),
            unshadowed: frames(PlaneSet::Unshadowed)
                .into_iter()
                .zip(&influence_direct)
                .map(|(f, d)| less(f, d.1))
                .collect(),
            shadow: frames(PlaneSet::Shadow)
                .into_iter()
                .zip(&influence_direct)
                .map(|(f, d)| less(f, d.1 - d.0))
                .collect(),
        })
    }
}
