//! Diffuse interreflection: light that reaches a point after bouncing off the scene's Lambertian
//! surfaces (object, ground, proxies), per cell and colour channel.
//!
//! With `T⁰_i` the direct transport of [`crate::transport`] and `ρ(q)` the albedo of the surface
//! first hit along `ω`, the transport after `B` bounces is the truncated Neumann series
//!
//! ```text
//! T_i,c(p) = T⁰_i(p) + (1/π) ∫_H ρ_c(q) T_i,c(q) max(0, n·ω) dω     (T at q with B − 1 bounces)
//! ```
//!
//! — RGB, because light reflected off the red ring is red. It is linear in the light, so a bundle
//! of such frames still blends exactly.
//!
//! **Estimator.** Per pixel, `samples` paths. The first direction of each is drawn from one of two
//! strategies and weighted by the multi-sample balance heuristic (unbiased for any mix): half from
//! the cones around the object's parts and the real occluders' ([`Scene::occluder_cones`]; uniform
//! within a cone chosen by solid angle), half cosine-weighted over the hemisphere; a sample's
//! weight is `(n·ω/π) / (n_cone·p_cone(ω) + n_cos·p_cos(ω))`. Cone samples are what make the
//! object's light on the floor smooth: it comes from a small solid angle that cosine samples rarely
//! hit. The same holds for a real post's light on the floor beside it (what the light from
//! shadows observes there, and what an albedo fit beside it takes as paint): against its faces'
//! form factors (`ρ/2 · Σ F` under a uniform sky), 256 paths with its cones scatter 9.0 % RMS
//! per floor point, 12.8 % with the stopping rule; without them 16.0 % and 46.8 %
//! (`tests/bounce.rs`, `a_posts_bounced_light_on_the_floor_is_its_faces_form_factor`).
//! Points on 2-D rank-1 lattices with a random shift (quasi-random, seeded), one per strategy and
//! batch of paths. **Progressive:** batches of `batch` paths until the estimate's standard error
//! — from the spread of the independent batch estimates — is within `tolerance` of the light
//! it estimates, in every plane ([`converged`]: on a real surface both the object's shadow `D`
//! and the light `Tˢ` the light from shadows observes), or `samples` paths are spent: far floor
//! that the object barely changes stops after two batches, its shadow, the floor beside a real
//! occluder and the object run longer. Further bounces continue each path with one
//! cosine-weighted direction. At every vertex `q` the direct transport `T⁰_i(q)` of *every* cell
//! is added (next-event estimation on the whole dome at once), on `secondary_strata²` strata per
//! traced cell.
//!
//! **With and without the object** are estimated on the same paths (common random numbers):
//! where a path does not meet the object, both worlds take the same vertices and share one
//! evaluation, so `D = Tˢ − T°` carries noise only from paths the object changes.

use crate::dome::Dome;
use crate::rng::{hash4, unit_pair};
use crate::scene::{Scene, SurfaceKind, SurfacePoint};
use crate::transport::{PointTransport, point_transport};
use glam::{DVec3, Vec3};
use std::f64::consts::{FRAC_1_PI, PI, TAU};

/// How interreflection is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BounceSettings {
    /// Bounces after the direct light (0: direct only).
    pub bounces: u32,
    /// Most paths per pixel.
    pub samples: u32,
    /// Paths per batch (half towards the object, half cosine-weighted); at least two batches.
    pub batch: u32,
    /// Stop once every plane's standard error is within this fraction of its level (see
    /// [`bounced_transport`]); 0: always `samples` paths.
    pub tolerance: f32,
    /// `k` of the direct transport at path vertices (`k²` rays per traced cell).
    pub secondary_strata: u32,
}

/// RGB transport of one point: index `3i + c` is cell `i`, channel `c`.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbTransport {
    /// `T°`, with the object.
    pub with_object: Vec<f32>,
    /// `Tˢ`, without it (empty when only the object's world was asked for).
    pub without_object: Vec<f32>,
    /// Rays traced for the bounces (paths and their vertices' shadow rays).
    pub rays: u64,
    /// Paths traced.
    pub paths: u32,
}

/// Mixed into the seed of the bounce paths.
const BOUNCE_SEED: u64 = 0x2545_f491_4f6c_dd1d;

/// The golden-ratio generator of the 2-D rank-1 lattice `((j + ½)/N, {j·φ})`.
const PHI_FRACTION: f64 = 0.618_033_988_749_894_9;

/// Direct transport from `direct` plus `settings.bounces` bounces, for `point` and every cell of
/// `dome`. `both` asks for the world without the object too (a real surface); an object point has
/// only `T°`. `seed` and `pixel` select the paths deterministically.
#[allow(clippy::too_many_arguments)]
pub fn bounced_transport(
    scene: &Scene,
    dome: &Dome,
    ground_integrals: &[f64],
    point: &SurfacePoint,
    direct: &PointTransport,
    settings: BounceSettings,
    seed: u64,
    pixel: u64,
    both: bool,
) -> RgbTransport {
    let n = dome.len();
    let rgb = |t: &[f32]| -> Vec<f32> { t.iter().flat_map(|&v| [v, v, v]).collect() };
    let mut out = RgbTransport {
        with_object: rgb(&direct.with_object),
        without_object: if both {
            rgb(&direct.without_object)
        } else {
            Vec::new()
        },
        rays: 0,
        paths: 0,
    };
    if settings.bounces == 0 || settings.samples == 0 {
        return out;
    }
    let normal = point.normal.as_dvec3();
    let origin = point.ray_origin();
    // The cones around the object's parts and the real occluders' (a post beside a floor pixel
    // is a small solid angle too: its bounced light from cosine samples alone is a handful of
    // paths).
    let around = scene.occluder_cones(point);
    let cones: Vec<crate::scene::Cone> =
        around.object.iter().chain(&around.real).copied().collect();
    let omegas: Vec<f64> = cones
        .iter()
        .map(|c| TAU * (1.0 - c.half_angle.cos()))
        .collect();
    let total_omega: f64 = omegas.iter().sum();
    let batch = settings.batch.clamp(1, settings.samples);
    let n_cone = if total_omega > 0.0 { batch / 2 } else { 0 };
    let n_cos = batch - n_cone;
    let key = seed ^ BOUNCE_SEED;
    let vertex = |q: &SurfacePoint, salt: u64| -> PointTransport {
        point_transport(
            scene,
            dome,
            ground_integrals,
            q,
            (settings.secondary_strata, None),
            key ^ salt,
            pixel,
            None,
        )
    };
    let planes = 3 * n;
    // Per batch: its estimate of the bounced light (both worlds); over batches: their sums and
    // the sums of squares of what the stopping rule holds (T° on the object; D = Tˢ − T° and Tˢ
    // on real surfaces).
    let (mut bo, mut bs) = (
        vec![0.0f32; planes],
        vec![0.0f32; if both { planes } else { 0 }],
    );
    let mut sums = BatchSums::new(planes, both);
    let batches = settings.samples.div_ceil(batch).max(1);
    let mut done = 0u32;
    for b in 0..batches {
        bo.iter_mut().for_each(|v| *v = 0.0);
        bs.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..batch {
            let (strategy, index, count) = if j < n_cone {
                (0u64, j, n_cone)
            } else {
                (1, j - n_cone, n_cos)
            };
            // Each batch a lattice of its own with its own random shift: batch estimates are
            // independent, so their spread estimates the error (randomized quasi-Monte Carlo).
            let shift = unit_pair(hash4(key, pixel, strategy, u64::from(b)));
            let u = (
                (f64::from(index) + 0.5) / f64::from(count) + shift.0,
                f64::from(index) * PHI_FRACTION + shift.1,
            );
            let u = (u.0.fract(), u.1.fract());
            let dir = if strategy == 0 {
                sample_cones(&cones, &omegas, total_omega, u)
            } else {
                cosine_direction(normal, u)
            };
            let c = normal.dot(dir);
            if c <= 0.0 {
                continue;
            }
            let p_cone = if total_omega > 0.0 {
                cones
                    .iter()
                    .filter(|k| dir.dot(k.axis) >= k.half_angle.cos())
                    .count() as f64
                    / total_omega
            } else {
                0.0
            };
            let weight =
                (c * FRAC_1_PI) / (f64::from(n_cone) * p_cone + f64::from(n_cos) * c * FRAC_1_PI);
            let path_key = hash4(key, pixel, u64::from(b * batch + j), 1);
            out.rays += trace_paths(
                scene,
                origin,
                dir.as_vec3(),
                Vec3::splat(weight as f32),
                settings.bounces,
                both,
                path_key,
                &vertex,
                (&mut bo, &mut bs),
                n,
            );
        }
        sums.add(&bo, &bs);
        done = b + 1;
        if done >= 2 && settings.tolerance > 0.0 && converged(&out, &sums, settings.tolerance) {
            break;
        }
    }
    let k = 1.0 / f64::from(done);
    for (t, s) in out.with_object.iter_mut().zip(&sums.o) {
        *t += (s * k) as f32;
    }
    for (t, s) in out.without_object.iter_mut().zip(&sums.s) {
        *t += (s * k) as f32;
    }
    out.paths = done * batch;
    out
}

/// Over the batches of one point so far: the sums of their estimates (`T°`, and `Tˢ` on a real
/// surface) and of the squares of what the stopping rule holds (`T°` on the object; `D = Tˢ − T°`
/// and `Tˢ` on a real surface).
struct BatchSums {
    o: Vec<f64>,
    s: Vec<f64>,
    sq: Vec<f64>,
    sq_s: Vec<f64>,
    batches: u32,
}

impl BatchSums {
    fn new(planes: usize, both: bool) -> Self {
        let real = if both { planes } else { 0 };
        Self {
            o: vec![0.0; planes],
            s: vec![0.0; real],
            sq: vec![0.0; planes],
            sq_s: vec![0.0; real],
            batches: 0,
        }
    }

    /// One batch's estimates, `bo` (`T°`) and `bs` (`Tˢ`, empty on the object).
    fn add(&mut self, bo: &[f32], bs: &[f32]) {
        let both = !self.s.is_empty();
        for p in 0..self.o.len() {
            self.o[p] += f64::from(bo[p]);
            let x = if both {
                self.s[p] += f64::from(bs[p]);
                self.sq_s[p] += f64::from(bs[p]).powi(2);
                bs[p] - bo[p]
            } else {
                bo[p]
            };
            self.sq[p] += f64::from(x) * f64::from(x);
        }
        self.batches += 1;
    }
}

/// Whether the bounces' estimate is good enough after `sums.batches` batches: for every plane `p`,
/// the standard error of each stored value's mean (from the spread of the batch estimates) is at
/// most `tolerance · (V_p + V̄)`, with `V` the plane's transport so far (`T°`, or `Tˢ` on a real
/// surface: a ratio's error under light from that cell alone) and `V̄` its mean over planes (so
/// that planes of cells that barely light the point need not be resolved finer than the light as a
/// whole). On the object the stored value is `T°`; on a real surface both `D = Tˢ − T°` (the
/// object's shadow) and `Tˢ` itself: `Tˢ` is what the light from shadows and `relight albedo`
/// observe, and beside a real occluder its bounced light (the post's faces lighting the floor)
/// is in `Tˢ` and `T°` alike, so `D` alone never sees its noise.
fn converged(out: &RgbTransport, sums: &BatchSums, tolerance: f32) -> bool {
    let BatchSums {
        o: sum_o,
        s: sum_s,
        sq,
        sq_s,
        batches,
    } = sums;
    let nb = f64::from(*batches);
    let both = !sum_s.is_empty();
    let level = |p: usize| -> f64 {
        if both {
            f64::from(out.without_object[p]) + sum_s[p] / nb
        } else {
            f64::from(out.with_object[p]) + sum_o[p] / nb
        }
    };
    let mean_level = (0..sq.len()).map(level).sum::<f64>() / sq.len().max(1) as f64;
    let tol = f64::from(tolerance);
    // The standard error of a mean over the batches, from its sum and sum of squares.
    let error = |sum: f64, sq: f64| -> f64 {
        let mean = sum / nb;
        (((sq / nb - mean * mean) * nb / (nb - 1.0)).max(0.0) / nb).sqrt()
    };
    (0..sq.len()).all(|p| {
        let bound = tol * (level(p) + mean_level);
        if both {
            error(sum_s[p] - sum_o[p], sq[p]) <= bound && error(sum_s[p], sq_s[p]) <= bound
        } else {
            error(sum_o[p], sq[p]) <= bound
        }
    })
}

/// One path's contribution to both worlds, from `origin` along `dir` with `throughput`, for up to
/// `bounces` vertices. Returns the rays traced.
#[allow(clippy::too_many_arguments)]
fn trace_paths(
    scene: &Scene,
    origin: Vec3,
    dir: Vec3,
    throughput: Vec3,
    bounces: u32,
    both: bool,
    path_key: u64,
    vertex: &dyn Fn(&SurfacePoint, u64) -> PointTransport,
    (with, without): (&mut Vec<f32>, &mut Vec<f32>),
    cells: usize,
) -> u64 {
    // The two worlds' states: (ray origin, direction, throughput), or None once a path has left.
    let mut o = Some((origin, dir, throughput));
    let mut s = both.then_some((origin, dir, throughput));
    let mut rays = 0u64;
    let add = |acc: &mut [f32], tp: Vec3, t: &[f32]| {
        for i in 0..cells {
            let v = t[i];
            if v != 0.0 {
                acc[3 * i] += tp.x * v;
                acc[3 * i + 1] += tp.y * v;
                acc[3 * i + 2] += tp.z * v;
            }
        }
    };
    for depth in 0..bounces {
        let hit_o = o.and_then(|(p, d, _)| {
            rays += 1;
            scene.intersect(p, d, true)
        });
        let shared = s.is_some() && o.is_some() && s.map(|x| (x.0, x.1)) == o.map(|x| (x.0, x.1));
        let hit_s = if shared {
            // The same ray: the without-world's hit is the with-world's unless that is the object.
            match &hit_o {
                Some(h) if matches!(h.kind, SurfaceKind::Object(_)) => {
                    rays += 1;
                    s.and_then(|(p, d, _)| scene.intersect(p, d, false))
                }
                h => *h,
            }
        } else {
            s.and_then(|(p, d, _)| {
                rays += 1;
                scene.intersect(p, d, false)
            })
        };
        let same_vertex = shared && hit_o.is_some() && hit_o == hit_s;
        let salt = hash4(path_key, u64::from(depth), 0, 0);
        let next = |q: &SurfacePoint, tp: Vec3| {
            let tp = tp * q.albedo;
            let u = unit_pair(hash4(path_key, u64::from(depth), 1, 0));
            let d = cosine_direction(q.normal.as_dvec3(), u).as_vec3();
            (q.ray_origin(), d, tp)
        };
        let (mut next_o, mut next_s) = (None, None);
        if same_vertex {
            let q = hit_o.expect("checked");
            let t = vertex(&q, salt);
            rays += t.rays;
            let (tpo, tps) = (
                o.expect("shared").2 * q.albedo,
                s.expect("shared").2 * q.albedo,
            );
            add(with, tpo, &t.with_object);
            add(without, tps, &t.without_object);
            next_o = Some(next(&q, o.expect("shared").2));
            next_s = Some(next(&q, s.expect("shared").2));
        } else {
            if let (Some(q), Some((_, _, tp))) = (&hit_o, o) {
                let t = vertex(q, salt);
                rays += t.rays;
                add(with, tp * q.albedo, &t.with_object);
                next_o = Some(next(q, tp));
            }
            if let (Some(q), Some((_, _, tp))) = (&hit_s, s) {
                let t = vertex(q, salt ^ 1);
                rays += t.rays;
                add(without, tp * q.albedo, &t.without_object);
                next_s = Some(next(q, tp));
            }
        }
        o = next_o;
        s = next_s;
        if o.is_none() && s.is_none() {
            break;
        }
    }
    rays
}

/// A direction with density `max(0, n·ω)/π` (Malley: a uniform disk point lifted to the
/// hemisphere).
pub fn cosine_direction(n: DVec3, (u, v): (f64, f64)) -> DVec3 {
    let r = u.sqrt();
    let phi = TAU * v;
    let (t, b) = n.any_orthonormal_pair();
    let z = (1.0 - u).max(0.0).sqrt();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalize()
}

/// A direction uniform within one of `cones`, the cone chosen with probability `Ω_k / ΣΩ`.
fn sample_cones(
    cones: &[crate::scene::Cone],
    omegas: &[f64],
    total: f64,
    (u, v): (f64, f64),
) -> DVec3 {
    let mut x = u * total;
    let mut k = cones.len() - 1;
    for (i, w) in omegas.iter().enumerate() {
        if x < *w {
            k = i;
            break;
        }
        x -= w;
    }
    // Reuse what is left of `u` within the chosen cone's share.
    let u = (x / omegas[k]).clamp(0.0, 1.0);
    let cone = cones[k];
    let cos_max = cone.half_angle.cos();
    let z = 1.0 - u * (1.0 - cos_max);
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = TAU * v;
    let (t, b) = cone.axis.any_orthonormal_pair();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + cone.axis * z).normalize()
}

/// An upper bound on the share of a point's irradiance that can come off the object: its parts'
/// solid angles `Σ Ω_k / π` (at most 1). It bounds the object's reflected light where the light
/// reaching the object is no brighter than the light reaching the point (albedo ≤ 1).
pub fn object_reflection_bound(scene: &Scene, point: &SurfacePoint) -> f64 {
    let cones = scene.occluder_cones(point).object;
    let omega: f64 = cones.iter().map(|c| TAU * (1.0 - c.half_angle.cos())).sum();
    (omega / PI).min(1.0)
}

/// The relative change the object makes to a real surface point under uniform light,
/// `Σ_i,c |Tˢ − T°| / Σ_i,c Tˢ` (0 when nothing reaches it).
pub fn relative_change(t: &RgbTransport) -> f64 {
    let (mut d, mut s) = (0.0f64, 0.0f64);
    for (a, b) in t.without_object.iter().zip(&t.with_object) {
        d += f64::from((a - b).abs());
        s += f64::from(*a);
    }
    if s > 0.0 { d / s } else { 0.0 }
}
