//! A near source's reference frames over a bundle's region: what the blend adds beside the dome.
//!
//! For each pixel of the region, the patch's transport ([`Patch::transport`]) at the surface
//! point the pixel sees: `T°` for object pixels, `Tˢ` and `D = Tˢ − T°` for influence pixels —
//! the layout of the dome's frames and of a disk's ([`crate::sun::SunFrames`]), so that a patch of
//! radiance `L` adds `L·T` to the sums and the composite is unchanged.

use super::Patch;
use crate::blend::BlendSums;
use crate::bundle::Bundle;
use crate::scene::{Camera, Scene};
use crate::sun::RegionHits;
use glam::Vec3;
use rayon::prelude::*;

/// One patch's transport over a bundle's region, in the bundle's storage order.
#[derive(Debug, Clone, PartialEq)]
pub struct NearFrames {
    /// The patch traced (its radiance unused: that is the per-update weight).
    pub patch: Patch,
    /// `T°` of each object pixel.
    pub object: Vec<f32>,
    /// `Tˢ` of each influence pixel.
    pub unshadowed: Vec<f32>,
    /// `D = Tˢ − T°` of each influence pixel.
    pub shadow: Vec<f32>,
    /// Shadow rays traced.
    pub rays: u64,
}

impl NearFrames {
    /// Trace `patch` for every pixel of `bundle`'s region as `camera` sees `scene`, on `side²`
    /// stratified samples over the patch per pixel, jittered by `(seed, pixel)`.
    pub fn render(
        camera: &Camera,
        scene: &Scene,
        bundle: &Bundle,
        patch: &Patch,
        side: u32,
        seed: u64,
    ) -> Self {
        let _span = tracing::info_span!("near_frames", side).entered();
        let hits = RegionHits::new(camera, scene, bundle);
        let region = bundle.region();
        let trace = |(h, &px): (&Option<crate::scene::SurfacePoint>, &u32)| match h {
            Some(p) => patch.transport(scene, p, side, (seed, u64::from(px)), true),
            None => super::NearTransport {
                with_object: 0.0,
                without_object: 0.0,
                rays: 0,
            },
        };
        let object: Vec<_> = hits
            .object
            .par_iter()
            .zip(&region.object.pixels)
            .map(trace)
            .collect();
        let influence: Vec<_> = hits
            .influence
            .par_iter()
            .zip(&region.influence.pixels)
            .map(trace)
            .collect();
        Self {
            patch: *patch,
            rays: object.iter().chain(&influence).map(|t| t.rays).sum(),
            object: object.iter().map(|t| t.with_object as f32).collect(),
            unshadowed: influence.iter().map(|t| t.without_object as f32).collect(),
            shadow: influence
                .iter()
                .map(|t| (t.without_object - t.with_object) as f32)
                .collect(),
        }
    }

    /// `sums += L · T` on all three sets (`sums` a blend of the same bundle).
    ///
    /// # Panics
    /// If `sums` is not of the bundle these frames were traced for.
    pub fn add_to(&self, radiance: Vec3, sums: &mut BlendSums) {
        Self::add_all(&[(self, radiance)], sums);
    }

    /// `sums += Σ_s L_s · T_s` for every patch at once: one pass over each set of sums however
    /// many patches (a room's are tens to hundreds; [`BlendSums::add_sources`]).
    ///
    /// # Panics
    /// If `sums` is not of the bundle the frames were traced for.
    pub fn add_all(sources: &[(&NearFrames, Vec3)], sums: &mut BlendSums) {
        let scalar: Vec<([&[f32]; 3], Vec3)> = sources
            .iter()
            .map(|(f, l)| ([&f.object[..], &f.unshadowed, &f.shadow], *l))
            .collect();
        sums.add_sources(&scalar, &[]);
    }
}
