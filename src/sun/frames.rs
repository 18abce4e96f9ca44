//! The transport of one disk source for every pixel of a bundle's region.
//!
//! For a pixel's surface point `p` with normal `n`, as the bake's cells but for the disk `D`:
//!
//! ```text
//! T_sun(p) = (1/π) ∫_D V(p, ω) max(0, n·ω) dω ≈ (1/π) (|D|/N) Σ_j V(ω_j) max(0, n·ω_j)
//! ```
//!
//! on `N = side²` directions stratified in solid angle over the disk ([`Sun::disk_samples`]);
//! `V` with the object for `T°`, without it for `Tˢ`. A direction outside every occluder cone is
//! visible without a ray, so an unshadowed pixel costs `N` dot products.

use super::SunBounce;
use super::region_hits::RegionHits;
use crate::blend::BlendSums;
use crate::bundle::Bundle;
use crate::env::Sun;
use crate::scene::{Camera, Scene, SurfacePoint};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::FRAC_1_PI;

/// A disk's transport over a bundle's region, in the bundle's storage order.
#[derive(Debug, Clone, PartialEq)]
pub struct SunFrames {
    /// The disk it was traced for (its radiance unused: that is the per-update weight).
    pub disk: Sun,
    /// `T°_sun` of each object pixel.
    pub object: Vec<f32>,
    /// `Tˢ_sun` of each influence pixel.
    pub unshadowed: Vec<f32>,
    /// `D_sun = Tˢ_sun − T°_sun` of each influence pixel.
    pub shadow: Vec<f32>,
    /// The disk's bounced light, for a bundle of interreflection frames ([`SunBounce`]); `None`
    /// for direct light.
    pub bounced: Option<SunBounce>,
    /// Shadow rays traced.
    pub rays: u64,
}

/// `(T°, Tˢ, rays)` of the disk at `p`; without `object`, `T°` is not traced (it is `Tˢ`).
fn point(
    scene: &Scene,
    p: &SurfacePoint,
    disk: &Sun,
    samples: &[DVec3],
    weight: f64,
    object: bool,
) -> (f64, f64, u64) {
    let n = p.normal.as_dvec3();
    let cones = scene.occluder_cones(p);
    // A disk that no cone reaches is unoccluded at every sample: the same sum as the loop below,
    // without a cone test per sample (most of the region under a sun).
    let reaches = |k: &crate::scene::Cone| {
        k.axis.angle_between(disk.direction) <= k.half_angle + disk.radius + 1e-9
    };
    let may_block = cones.real.iter().any(reaches)
        || (object && cones.object.iter().any(reaches))
        || (cones.ground_below && disk.direction.z < disk.radius.sin());
    if !may_block {
        let c: f64 = samples.iter().map(|d| n.dot(*d).max(0.0)).sum();
        return (c * weight, c * weight, 0);
    }
    let origin = p.ray_origin();
    let (mut with, mut without, mut rays) = (0.0, 0.0, 0);
    for &d in samples {
        let c = n.dot(d);
        if c <= 0.0 {
            continue;
        }
        let inside = |cones: &[crate::scene::Cone]| {
            cones.iter().any(|k| d.dot(k.axis) >= k.half_angle.cos())
        };
        let (real, object_cone) = (
            inside(&cones.real) || (cones.ground_below && d.z < 0.0),
            object && inside(&cones.object),
        );
        let df: Vec3 = d.as_vec3();
        let by_real = real && {
            rays += 1;
            scene.blocked_by_real(origin, df)
        };
        if by_real {
            continue;
        }
        without += c;
        let by_object = object_cone && {
            rays += 1;
            scene.blocked_by_object(origin, df)
        };
        if !by_object {
            with += c;
        }
    }
    (with * weight, without * weight, rays)
}

/// `Tˢ` of `disk` at each of `points`, on `side²` directions over the disk: the disk's transport
/// without the virtual object, as [`SunFrames::render`] computes it for the bundle's region (the
/// light from shadows' column of a sun it searches for, [`crate::inverse::ShadowLight::estimate_with_suns`]).
pub fn unshadowed_at(scene: &Scene, points: &[SurfacePoint], disk: &Sun, side: u32) -> Vec<f64> {
    let samples: Vec<DVec3> = disk.disk_samples(side.max(1)).collect();
    let weight = FRAC_1_PI * disk.solid_angle() / samples.len() as f64;
    points
        .par_iter()
        .map(|p| point(scene, p, disk, &samples, weight, false).1)
        .collect()
}

impl SunFrames {
    /// Trace `disk` (direction and radius; scene frame) for every pixel of `bundle`'s region as
    /// `camera` sees `scene`, on `side²` directions over the disk; with a bundle of
    /// interreflection frames, its bounced light too ([`SunBounce::from_bundle`]).
    pub fn render(camera: &Camera, scene: &Scene, bundle: &Bundle, disk: &Sun, side: u32) -> Self {
        let _span = tracing::info_span!("sun_frames", side).entered();
        let samples: Vec<DVec3> = disk.disk_samples(side.max(1)).collect();
        let weight = FRAC_1_PI * disk.solid_angle() / samples.len() as f64;
        let hits = RegionHits::new(camera, scene, bundle);
        let object: Vec<(f32, u64)> = hits
            .object
            .par_iter()
            .map(|h| match h {
                Some(p) => {
                    let (t, _, rays) = point(scene, p, disk, &samples, weight, true);
                    (t as f32, rays)
                }
                None => (0.0, 0),
            })
            .collect();
        let influence: Vec<(f32, f32, u64)> = hits
            .influence
            .par_iter()
            .map(|h| match h {
                Some(p) => {
                    let (with, without, rays) = point(scene, p, disk, &samples, weight, true);
                    (without as f32, (without - with) as f32, rays)
                }
                None => (0.0, 0.0, 0),
            })
            .collect();
        Self {
            disk: *disk,
            bounced: SunBounce::from_bundle(scene, bundle, disk, side, &hits),
            rays: object.iter().map(|o| o.1).sum::<u64>()
                + influence.iter().map(|i| i.2).sum::<u64>(),
            object: object.into_iter().map(|o| o.0).collect(),
            unshadowed: influence.iter().map(|i| i.0).collect(),
            shadow: influence.iter().map(|i| i.1).collect(),
        }
    }

    /// The disk as a point source of the light's spherical harmonics at `radiance`: its
    /// direction and `L·ΔΩ` (what a harmonic-image object adds as `L ΔΩ Y_lm(ω)`).
    pub fn point_source(&self, radiance: Vec3) -> (DVec3, Vec3) {
        (
            self.disk.direction,
            radiance * self.disk.solid_angle() as f32,
        )
    }

    /// `sums += L · T_sun` on all three sets (`sums` a blend of the same bundle).
    ///
    /// # Panics
    /// If `sums` is not of the bundle these frames were traced for.
    pub fn add_to(&self, radiance: Vec3, sums: &mut BlendSums) {
        Self::add_all(&[(self, radiance)], sums);
    }

    /// `sums += Σ_s L_s · T_s` for every source at once: one pass over each set of sums, however
    /// many sources (a room's lamps cost one pass, not one each); `T_s` the direct transport plus,
    /// where the frames have it, the bounced one (`L_s ⊙ I_s`, RGB).
    ///
    /// # Panics
    /// If `sums` is not of the bundle the frames were traced for.
    pub fn add_all(sources: &[(&SunFrames, Vec3)], sums: &mut BlendSums) {
        let scalar: Vec<([&[f32]; 3], Vec3)> = sources
            .iter()
            .map(|(f, l)| ([&f.object[..], &f.unshadowed, &f.shadow], *l))
            .collect();
        let rgb: Vec<([&[[f32; 3]]; 3], Vec3)> = sources
            .iter()
            .filter_map(|(f, l)| {
                let b = f.bounced.as_ref()?;
                Some(([&b.object[..], &b.unshadowed, &b.shadow], *l))
            })
            .collect();
        sums.add_sources(&scalar, &rgb);
    }
}
