//! A simulated capture rig for appearance sampling (paper §4): the object in its scene, seen by
//! the camera, lit by one distant point light — or by an *extended light source* (ELS), a
//! uniform disk of light — at each direction of a [`SamplingPlan`](crate::harmonics::SamplingPlan), and the harmonic images the
//! plan's quadrature makes of those images.
//!
//! The image under a point light from `ω` (unit radiance over a unit solid angle) is
//! `I_ω(p) = f(ω, ωo) V(p, ω) max(0, n·ω)` with `f` the part's BRDF (`ρ/π` for a diffuse one,
//! [`crate::scene::brdf`] for a glossy one) and `ωo` towards the camera, so that the object under light `L` is `∫ L(ω) I_ω dω`;
//! its harmonic images are `H_lm = ∫ Y_lm(ω) I_ω dω ≈ Σ_s w_s Y_lm(ω_s) I_{ω_s}` — exact only if
//! `I_ω` is band-limited in `ω`, which a shadow edge or the horizon is not: the rest aliases.
//!
//! An ELS image is `J_ω = ∫ k(ω·ω') I_ω' dω'` with `k` the source's normalized angular profile,
//! here a cap of radius `α` (`k = 1/Ω_cap` inside). By Funk–Hecke its harmonics are those of `I`
//! times `λ_l = 2π ∫ k(t) P_l(t) dt = (2π/Ω_cap)(P_{l−1}(cos α) − P_{l+1}(cos α))/(2l+1)`
//! (`λ_0 = 1`); dividing `λ_l` out gives `H_lm` from images that are smoother in `ω`, so alias
//! less ([`cap_eigenvalues`]).

pub use crate::harmonics::samples::{HarmonicSums, cap_eigenvalues, harmonic_images, relight};
use crate::scene::{Camera, Scene, SurfacePoint, reflectance};
use glam::{DVec2, DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::TAU;

/// The rig: the object's pixels and the surface points they see.
pub struct Rig<'a> {
    scene: &'a Scene,
    points: Vec<Option<SurfacePoint>>,
    eye: DVec3,
}

impl<'a> Rig<'a> {
    /// A rig over raster `pixels` of `camera` (e.g. a bundle's object pixels).
    pub fn new(camera: &Camera, scene: &'a Scene, pixels: &[u32]) -> Self {
        let (w, _) = camera.size();
        let origin = camera.position.as_vec3();
        let points = pixels
            .iter()
            .map(|&p| {
                let c = DVec2::new(f64::from(p % w) + 0.5, f64::from(p / w) + 0.5);
                camera.ray(c).and_then(|d| scene.intersect(origin, d, true))
            })
            .collect();
        Self {
            scene,
            points,
            eye: camera.position,
        }
    }

    /// The raster pixels of `camera` whose ray meets the object first: what a rig's harmonic
    /// images are kept for (elsewhere they are zero).
    pub fn object_pixels(camera: &Camera, scene: &Scene) -> Vec<u32> {
        let (w, h) = camera.size();
        let origin = camera.position.as_vec3();
        (0..w * h)
            .into_par_iter()
            .filter(|&p| {
                let c = DVec2::new(f64::from(p % w) + 0.5, f64::from(p / w) + 0.5);
                camera
                    .ray(c)
                    .and_then(|d| scene.intersect(origin, d, true))
                    .is_some_and(|s| matches!(s.kind, crate::scene::SurfaceKind::Object(_)))
            })
            .collect()
    }

    /// `I_ω` at every pixel: `f(ω, ωo) V max(0, n·ω)`, the object and the real scene as occluders.
    pub fn point_image(&self, w: DVec3) -> Vec<[f32; 3]> {
        self.points
            .par_iter()
            .map(|p| match p {
                Some(p) => self.lit(p, w).to_array(),
                None => [0.0; 3],
            })
            .collect()
    }

    /// `J_ω`: the mean of `I_ω'` over a cap of radius `radius` about `w`, on `side²` stratified
    /// directions uniform in solid angle.
    pub fn els_image(&self, w: DVec3, radius: f64, side: u32) -> Vec<[f32; 3]> {
        let dirs = cap_directions(w, radius, side);
        let k = 1.0 / dirs.len() as f32;
        self.points
            .par_iter()
            .map(|p| match p {
                Some(p) => (dirs.iter().map(|d| self.lit(p, *d)).sum::<Vec3>() * k).to_array(),
                None => [0.0; 3],
            })
            .collect()
    }

    fn lit(&self, p: &SurfacePoint, w: DVec3) -> Vec3 {
        let c = p.normal.as_dvec3().dot(w);
        if c <= 0.0 {
            return Vec3::ZERO;
        }
        let o = p.ray_origin();
        let d = w.as_vec3();
        if self.scene.blocked_by_real(o, d) || self.scene.blocked_by_object(o, d) {
            return Vec3::ZERO;
        }
        let wo = (self.eye - p.position.as_dvec3()).normalize();
        let n = p.normal.as_dvec3();
        (reflectance(p.albedo, p.specular.as_ref(), n, w, wo) * c).as_vec3()
    }
}

/// `side²` directions stratified uniformly over the cap of radius `radius` about unit `w`.
pub fn cap_directions(w: DVec3, radius: f64, side: u32) -> Vec<DVec3> {
    let side = side.max(1);
    let (t, b) = w.any_orthonormal_pair();
    let cos_a = radius.cos();
    let mut out = Vec::with_capacity((side * side) as usize);
    for i in 0..side {
        for j in 0..side {
            let u = (f64::from(i) + 0.5) / f64::from(side);
            let v = (f64::from(j) + 0.5) / f64::from(side);
            let z = 1.0 - u * (1.0 - cos_a);
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = TAU * v;
            out.push((t * (r * phi.cos()) + b * (r * phi.sin()) + w * z).normalize());
        }
    }
    out
}
