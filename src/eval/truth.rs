//! The truth renderer: the same scene and camera lit by a continuous environment instead of the dome.
//!
//! For a Lambertian point with normal `n` and albedo `ρ`,
//!
//! ```text
//! L_out = (ρ/π) ∫ L(ω) V(ω) max(0, n·ω) dω ≈ (ρ/π) Σ_k L̄_k V(ω_k) max(0, n·ω_k) ΔΩ
//! ```
//!
//! on a fine equal-area quadrature grid (default 65 536 cells over the dome's domain, ≈ 0.56° apart —
//! not the 400-cell dome, so comparing against it is not circular), with `L̄_k` the environment's mean
//! over grid cell `k` and `ω_k` the cell's centre (or, where the environment knows it, the
//! cell's luminance-weighted centroid: a lat-long map's one-texel sun). The unoccluded sum is computed once per normal; only
//! grid cells inside an occluder's cone are ray-traced.
//!
//! **Interreflection** ([`render_with_bounces`]): `L(p) = ρ(p) ⊙ [E(p)/π + (1/π)∫ L(q) cos dω]`,
//! truncated after `bounces` bounces, by path tracing: per pixel `paths` cosine-weighted paths on
//! jittered strata (the density `cos/π` cancels the integral's weight, so a path's first vertex
//! adds `ρ(q)·E(q)/π`), continued with one cosine direction per vertex; every vertex is shaded by
//! the direct sum above on its own quadrature (a coarser grid is enough for light that has bounced
//! once). None of the bake's estimator — cells, cones to sample towards, common paths — is used;
//! only the cosine mapping ([`crate::transport::bounce::cosine_direction`]) is shared.
//!
//! **Glossy parts** ([`crate::scene::brdf`]): `L_out = Σ_k L̄_k f(ω_k, ωo) V max(0, n·ω_k) ΔΩ` with
//! `ωo` towards the camera, every cell summed per point ([`Quadrature::shade_glossy`]). With
//! bounces, the light that reaches a glossy point (and that a path carries on from one) is
//! reflected by its diffuse lobe only: a path tracer's glossy bounces are not built (the bake
//! refuses glossy parts, so no bounce comparison has one).
//!
//! **Near sources** ([`Quadrature::with_near`], [`crate::near::Patch`]): a lamp at a finite
//! distance adds `Σ L ∫ V max(0, n·ω) dω` over its area, exactly by Lambert's contour formula
//! where no occluder's cone reaches it, else on `4^levels` sub-triangles each exact and visible
//! or not by the segment to its centroid.
//!
//! Small bright disks ([`Environment::disks`]: the sun, lamps) are not put on the grid — a grid cell
//! would turn a 0.53° sun into a point light at the cell's centre, moved by up to half a cell. Each
//! disk is integrated on its own, on [`DISK_SAMPLES`] stratified directions over the disk, each
//! standing for `L_disk ΔΩ_disk / DISK_SAMPLES`, so shadows get the disk's true penumbra.

use crate::dome::{Domain, Dome, DomeSpec};
use crate::env::Environment;
use crate::near::{Patch, projected_solid_angle};
use crate::scene::{Camera, Scene, SurfaceKind, SurfacePoint, reflectance};
use crate::transport::bounce::cosine_direction;
use glam::{DVec2, DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::FRAC_1_PI;
use std::sync::atomic::{AtomicU64, Ordering};

/// Default number of quadrature cells.
pub const DEFAULT_QUADRATURE_CELLS: u32 = 65_536;

/// Directions per disk (a 32 × 32 stratified grid, rings of equal area × azimuths): a sun's
/// 0.53° penumbra in 32 steps, within 0.015 of the disk's exact visible area behind an edge
/// (`tests/truth.rs`). An 8 × 8 grid left 0.07: a staircase that a fit of the sun's direction and
/// radius to the truth's shadows fitted (the radius found 0.13–0.24° for 0.265°), and that made a
/// lamp 3° in radius 64 point lights; finer than the 16 × 16 of `[run] sun`'s columns, so the truth
/// does not share their steps.
pub const DISK_SAMPLES: u32 = 1024;

/// Ground-truth images, linear RGB, row-major. Pixels that see nothing are zero.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthImages {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// With the virtual object.
    pub with_object: Vec<[f32; 3]>,
    /// Without it (the real scene's proxy alone).
    pub without_object: Vec<[f32; 3]>,
}

/// The environment prepared on a quadrature grid.
pub struct Quadrature {
    grid: Dome,
    means: Vec<DVec3>,
    directions: Vec<DVec3>,
    /// Directions over the disks, and the radiance × solid angle each stands for.
    disk_directions: Vec<DVec3>,
    disk_weights: Vec<DVec3>,
    ground_unoccluded: DVec3,
    /// Near sources ([`Quadrature::with_near`]): each patch and its sub-triangles.
    near: Vec<(Patch, Vec<Patch>)>,
}

impl Quadrature {
    /// Average `env` over a grid of `cells` cells on `domain`.
    ///
    /// # Errors
    /// A [`crate::dome::DomeError`] if `cells` is 0.
    pub fn new(
        env: &dyn Environment,
        domain: Domain,
        cells: u32,
    ) -> Result<Self, crate::dome::DomeError> {
        let grid = Dome::new(DomeSpec { cells, domain })?;
        let disks = env.disks();
        let means = if disks.is_empty() {
            env.cell_means(grid.partition())
        } else {
            crate::env::supersampled_means(&crate::env::WithoutDisks(env), grid.partition(), 4)
        };
        // Each cell's light at its centroid where the environment knows it (a lat-long map):
        // a sun smaller than a cell shades from where it is, not from the cell's centre.
        let directions: Vec<DVec3> = disks
            .is_empty()
            .then(|| env.cell_centroids(grid.partition()))
            .flatten()
            .unwrap_or_else(|| grid.cells().iter().map(|c| c.bounds.centre()).collect());
        let side = f64::from(DISK_SAMPLES).sqrt() as u32;
        let (mut disk_directions, mut disk_weights) = (Vec::new(), Vec::new());
        for disk in &disks {
            let w = disk.radiance * (disk.solid_angle() / f64::from(side * side));
            // Only the part of a disk inside the domain counts, as for the grid.
            for d in disk.disk_samples(side) {
                if grid.partition().cell_of(d).is_some() {
                    disk_directions.push(d);
                    disk_weights.push(w);
                }
            }
        }
        let mut q = Self {
            grid,
            means,
            directions,
            disk_directions,
            disk_weights,
            ground_unoccluded: DVec3::ZERO,
            near: Vec::new(),
        };
        q.ground_unoccluded = q.unoccluded(DVec3::Z);
        Ok(q)
    }

    /// Light `patches` (near sources, [`crate::near`]) beside the distant light: each is integrated
    /// exactly where no occluder's cone reaches it ([`crate::near::projected_solid_angle`]), else
    /// on its `4^levels` sub-triangles, each exact and visible or not by the ray to its centroid
    /// (a segment: the ray stops at the patch). None of the bake's sampling is used.
    pub fn with_near(mut self, patches: &[Patch], levels: u32) -> Self {
        self.near = patches.iter().map(|p| (*p, p.subdivided(levels))).collect();
        self
    }

    /// `Σ_patches L ∫ V f max(0, n·ω) dω` at `p` over the near sources, `f(ω)` the reflectance
    /// (`1` for irradiance).
    fn near_light(
        &self,
        scene: &Scene,
        p: &SurfacePoint,
        with_object: bool,
        f: impl Fn(DVec3) -> DVec3,
    ) -> DVec3 {
        if self.near.is_empty() {
            return DVec3::ZERO;
        }
        let n = p.normal.as_dvec3();
        let origin = p.ray_origin();
        let o = origin.as_dvec3();
        let cones = scene.occluder_cones(p);
        let ground = f64::from(scene.ground().0);
        let mut sum = DVec3::ZERO;
        for (patch, pieces) in &self.near {
            let cone = patch.cone_from(o);
            let meets = |k: &crate::scene::Cone| {
                k.axis.angle_between(cone.axis) <= k.half_angle + cone.half_angle
            };
            let may_block = cones.real.iter().any(meets)
                || (with_object && cones.object.iter().any(meets))
                || (cones.ground_below && patch.corners.iter().any(|c| c.z < ground));
            let whole = [*patch];
            let parts: &[Patch] = if may_block { pieces } else { &whole };
            for piece in parts {
                let psa = projected_solid_angle(o, n, &piece.corners);
                if psa <= 0.0 {
                    continue;
                }
                let to = piece.centroid() - o;
                let r = to.length();
                let d = to / r;
                if may_block {
                    let (df, t_max) = (d.as_vec3(), r as f32);
                    if scene.blocked_by_real_within(origin, df, t_max)
                        || (with_object && scene.blocked_by_object_within(origin, df, t_max))
                    {
                        continue;
                    }
                }
                sum += piece.radiance * f(d) * psa;
            }
        }
        sum
    }

    /// Irradiance on an unoccluded face looking up (`n = +z`): `Σ_k L̄_k max(0, ω_k·z) ΔΩ` plus the
    /// disks'; what the ground sees where nothing shades it.
    pub fn unoccluded_ground(&self) -> DVec3 {
        self.ground_unoccluded
    }

    /// `Σ_k L̄_k max(0, n·ω_k) ΔΩ`.
    fn unoccluded(&self, n: DVec3) -> DVec3 {
        let d_omega = self.grid.partition().cell_solid_angle();
        let mut sum = DVec3::ZERO;
        for (l, d) in self.means.iter().zip(&self.directions) {
            let c = n.dot(*d);
            if c > 0.0 {
                sum += *l * c;
            }
        }
        let mut disks = DVec3::ZERO;
        for (w, d) in self.disk_weights.iter().zip(&self.disk_directions) {
            disks += *w * n.dot(*d).max(0.0);
        }
        sum * d_omega + disks
    }

    /// The grid cells that an occluder may hide at `p` (sorted, once each), and the cones.
    fn candidates(
        &self,
        scene: &Scene,
        p: &SurfacePoint,
        with_object: bool,
    ) -> (crate::scene::OccluderCones, Vec<u32>) {
        let mut cones = scene.occluder_cones(p);
        if !with_object {
            cones.object.clear();
        }
        // Only grid cells inside a cone can be occluded: gather them (a cell may be in several cones).
        let mut cells: Vec<u32> = Vec::new();
        let partition = self.grid.partition();
        for c in cones.object.iter().chain(&cones.real) {
            partition.for_each_cell_in_cone(c.axis, c.half_angle, |i| cells.push(i));
        }
        if cones.ground_below {
            for (i, cell) in self.grid.cells().iter().enumerate() {
                if cell.bounds.z_bottom < 0.0 {
                    cells.push(i as u32);
                }
            }
        }
        cells.sort_unstable();
        cells.dedup();
        (cones, cells)
    }

    /// Radiance towards unit `wo` of a point with a glossy lobe ([`crate::scene::brdf`]):
    /// `Σ_k L̄_k f(ω_k, ωo) V(ω_k) max(0, n·ω_k) ΔΩ` plus the disks'. The BRDF depends on `ωo`, so
    /// every grid cell is summed per point (no unoccluded sum per normal).
    pub fn shade_glossy(
        &self,
        scene: &Scene,
        p: &SurfacePoint,
        wo: DVec3,
        with_object: bool,
    ) -> DVec3 {
        let n = p.normal.as_dvec3();
        let spec = p.specular.as_ref();
        let (cones, cells) = self.candidates(scene, p, with_object);
        let origin = p.ray_origin();
        let hidden = |d: DVec3| {
            let df: Vec3 = d.as_vec3();
            scene.blocked_by_real(origin, df)
                || (with_object && scene.blocked_by_object(origin, df))
        };
        let mut sum = DVec3::ZERO;
        let mut next = cells.iter().copied().peekable();
        for (k, (l, &d)) in self.means.iter().zip(&self.directions).enumerate() {
            let candidate = next.next_if_eq(&(k as u32)).is_some();
            let c = n.dot(d);
            if c <= 0.0 || (candidate && hidden(d)) {
                continue;
            }
            sum += *l * reflectance(p.albedo, spec, n, d, wo) * c;
        }
        sum *= self.grid.partition().cell_solid_angle();
        for (w, &d) in self.disk_weights.iter().zip(&self.disk_directions) {
            let c = n.dot(d);
            if c <= 0.0 || (cones.contains(d) && hidden(d)) {
                continue;
            }
            sum += *w * reflectance(p.albedo, spec, n, d, wo) * c;
        }
        sum + self.near_light(scene, p, with_object, |d| {
            reflectance(p.albedo, spec, n, d, wo)
        })
    }

    /// Irradiance / π at `p` (multiply by albedo for radiance), with or without the object as occluder.
    pub fn shade(&self, scene: &Scene, p: &SurfacePoint, with_object: bool) -> DVec3 {
        let n = p.normal.as_dvec3();
        let total = if p.kind == SurfaceKind::Ground {
            self.ground_unoccluded
        } else {
            self.unoccluded(n)
        };
        let (cones, cells) = self.candidates(scene, p, with_object);
        let partition = self.grid.partition();
        let origin = p.ray_origin();
        let d_omega = partition.cell_solid_angle();
        let mut blocked = DVec3::ZERO;
        for &k in &cells {
            let d = self.directions[k as usize];
            let c = n.dot(d);
            if c <= 0.0 {
                continue;
            }
            let df: Vec3 = d.as_vec3();
            let hidden = scene.blocked_by_real(origin, df)
                || (with_object && scene.blocked_by_object(origin, df));
            if hidden {
                blocked += self.means[k as usize] * c;
            }
        }
        blocked *= d_omega;
        // The disks, direction by direction, traced where a cone reaches them.
        for (w, &d) in self.disk_weights.iter().zip(&self.disk_directions) {
            let c = n.dot(d);
            if c <= 0.0 || !cones.contains(d) {
                continue;
            }
            let df: Vec3 = d.as_vec3();
            if scene.blocked_by_real(origin, df)
                || (with_object && scene.blocked_by_object(origin, df))
            {
                blocked += *w * c;
            }
        }
        ((total - blocked).max(DVec3::ZERO)
            + self.near_light(scene, p, with_object, |_| DVec3::ONE))
            * FRAC_1_PI
    }
}

/// Render the truth images of `scene` through `camera` under `env`, integrated over `domain` on
/// `cells` quadrature cells. `progress` gets the rows finished so far.
///
/// # Errors
/// A [`crate::dome::DomeError`] if `cells` is 0.
pub fn render_truth(
    camera: &Camera,
    scene: &Scene,
    env: &dyn Environment,
    domain: Domain,
    cells: u32,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<TruthImages, crate::dome::DomeError> {
    let _span = tracing::info_span!("truth", cells).entered();
    let q = Quadrature::new(env, domain, cells)?;
    Ok(render_with(camera, scene, &q, progress))
}

/// [`render_truth`] with a prepared quadrature (reuse it across frames under one environment).
pub fn render_with(
    camera: &Camera,
    scene: &Scene,
    q: &Quadrature,
    progress: &(dyn Fn(u64) + Sync),
) -> TruthImages {
    render_layers(camera, scene, q, true, None, progress)
}

/// Interreflection for [`render_with_bounces`].
#[derive(Clone, Copy)]
pub struct TruthBounces<'a> {
    /// Bounces after the direct light.
    pub bounces: u32,
    /// Paths per pixel (rounded down to a square of jittered strata).
    pub paths: u32,
    /// Seed of the paths.
    pub seed: u64,
    /// The quadrature that shades path vertices.
    pub vertex: &'a Quadrature,
}

/// [`render_with`] plus `b.bounces` bounces of diffuse interreflection, in both images.
pub fn render_with_bounces(
    camera: &Camera,
    scene: &Scene,
    q: &Quadrature,
    b: &TruthBounces<'_>,
    progress: &(dyn Fn(u64) + Sync),
) -> TruthImages {
    render_layers(camera, scene, q, true, Some(b), progress)
}

impl TruthBounces<'_> {
    /// `(1/π)∫ L(q) cos dω` at `p` (multiply by `p`'s albedo for radiance): the mean over `side²`
    /// stratified cosine paths (`side = ⌊√paths⌋`) of the radiance each brings back, up to
    /// `bounces` vertices deep. `pixel` selects the paths.
    pub fn indirect(
        &self,
        scene: &Scene,
        p: &SurfacePoint,
        with_object: bool,
        pixel: u64,
    ) -> DVec3 {
        use crate::rng::{hash4, unit_pair};
        let b = self;
        if b.bounces == 0 {
            return DVec3::ZERO;
        }
        let side = f64::from(b.paths.max(1)).sqrt().floor().max(1.0) as u32;
        let key = b.seed ^ 0x6a09_e667_f3bc_c909 ^ u64::from(with_object);
        let mut sum = DVec3::ZERO;
        for j in 0..side * side {
            let (ju, jv) = unit_pair(hash4(key, pixel, u64::from(j), 0));
            let u = (
                (f64::from(j / side) + ju) / f64::from(side),
                (f64::from(j % side) + jv) / f64::from(side),
            );
            let mut dir = cosine_direction(p.normal.as_dvec3(), u);
            let mut from = p.ray_origin();
            let mut throughput = DVec3::ONE;
            for depth in 0..b.bounces {
                let Some(q) = scene.intersect(from, dir.as_vec3(), with_object) else {
                    break;
                };
                let lobe = q.specular.map_or(1.0, |s| 1.0 - f64::from(s.weight));
                throughput *= q.albedo.as_dvec3() * lobe;
                sum += throughput * b.vertex.shade(scene, &q, with_object);
                let v = unit_pair(hash4(key, pixel, u64::from(j), 1 + u64::from(depth)));
                dir = cosine_direction(q.normal.as_dvec3(), v);
                from = q.ray_origin();
            }
        }
        sum / f64::from(side * side)
    }
}

/// The image without the object only: what the real camera sees of the modelled scene. Cheap where
/// nothing real occludes (the unoccluded sum is computed once per normal).
pub fn render_without_object(camera: &Camera, scene: &Scene, q: &Quadrature) -> Vec<[f32; 3]> {
    render_layers(camera, scene, q, false, None, &|_| {}).without_object
}

fn render_layers(
    camera: &Camera,
    scene: &Scene,
    q: &Quadrature,
    with_layer: bool,
    bounces: Option<&TruthBounces<'_>>,
    progress: &(dyn Fn(u64) + Sync),
) -> TruthImages {
    let (w, h) = camera.size();
    let origin = camera.position.as_vec3();
    let done = AtomicU64::new(0);
    type Rows = (Vec<[f32; 3]>, Vec<[f32; 3]>);
    let rows: Vec<Rows> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut with = vec![[0.0; 3]; if with_layer { w as usize } else { 0 }];
            let mut without = vec![[0.0; 3]; w as usize];
            for x in 0..w {
                let px = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let Some(dir) = camera.ray(px) else { continue };
                let pixel = u64::from(y * w + x);
                let radiance = |p: &SurfacePoint, obj: bool| {
                    let indirect = bounces.map(|b| b.indirect(scene, p, obj, pixel));
                    match p.specular {
                        None => {
                            let e = q.shade(scene, p, obj) + indirect.unwrap_or_default();
                            (p.albedo.as_dvec3() * e).as_vec3().to_array()
                        }
                        Some(s) => {
                            // Bounced light reaches a glossy point's diffuse lobe only.
                            let diffuse = p.albedo.as_dvec3() * (1.0 - f64::from(s.weight));
                            let wo = -dir.as_dvec3();
                            (q.shade_glossy(scene, p, wo, obj)
                                + diffuse * indirect.unwrap_or_default())
                            .as_vec3()
                            .to_array()
                        }
                    }
                };
                if with_layer && let Some(p) = scene.intersect(origin, dir, true) {
                    with[x as usize] = radiance(&p, true);
                }
                if let Some(p) = scene.intersect(origin, dir, false) {
                    without[x as usize] = radiance(&p, false);
                }
            }
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            (with, without)
        })
        .collect();
    let mut out = TruthImages {
        width: w,
        height: h,
        with_object: Vec::with_capacity(if with_layer { (w * h) as usize } else { 0 }),
        without_object: Vec::with_capacity((w * h) as usize),
    };
    for (a, b) in rows {
        out.with_object.extend(a);
        out.without_object.extend(b);
    }
    out
}
