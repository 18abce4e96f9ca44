//! Which camera pixels the light is solved from, and their transport `T_ji` (once per scene).
//!
//! Candidates are the camera's pixels on a grid (at most [`CANDIDATES`] of them) that see the real
//! scene: the ground or a real occluder's proxy (the virtual object is not in the camera image). A
//! candidate is *shadowed* when some cell reaches it at under [`SHADOWED`] of its unoccluded
//! transport `E_i(n)/π`: only those tell cells apart. All shadowed candidates are kept, and lit ones
//! up to a third of the set (they fix the total light: an unoccluded pixel sees every cell alike);
//! past `max_pixels` the set is thinned evenly.
//!
//! `shadow_coverage[i]` counts the kept pixels from which cell `i` is occluded: a cell covered by
//! none is *unobservable from these shadows* — only its share of the total light is known, and the
//! regularizer ([`super::regularize`]) gives it its neighbours' light.

use crate::dome::Dome;
use crate::scene::{Camera, Scene, SurfaceKind};
use crate::transport::{cosine_integrals, point_transport};
use glam::{DVec2, DVec3, Vec3};
use nalgebra::DMatrix;
use rayon::prelude::*;
use std::f64::consts::FRAC_1_PI;

/// Most candidate pixels looked at (a grid over the image).
pub const CANDIDATES: u32 = 16_384;

/// A pixel is shadowed where a cell reaches it at under this fraction of its unoccluded transport.
pub const SHADOWED: f64 = 0.9;

/// The observed pixels and their transport.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Camera size.
    pub width: u32,
    /// Camera size.
    pub height: u32,
    /// Image index (`y·width + x`) of each observed pixel.
    pub pixels: Vec<u32>,
    /// Its surface's linear albedo `ρ_j`.
    pub albedo: Vec<Vec3>,
    /// Whether it is in a real shadow of some cell.
    pub shadowed: Vec<bool>,
    /// Whether it is on the ground (else on a real occluder's proxy).
    pub on_ground: Vec<bool>,
    /// `T_ji`, one row per pixel, one column per cell.
    pub transport: DMatrix<f64>,
    /// Per cell: observed pixels from which it is occluded.
    pub shadow_coverage: Vec<u32>,
}

impl Observation {
    /// Cells no observed pixel sees occluded.
    pub fn unobservable(&self) -> Vec<u32> {
        (0..self.shadow_coverage.len() as u32)
            .filter(|&i| self.shadow_coverage[i as usize] == 0)
            .collect()
    }

    /// Observed pixels in a real shadow.
    pub fn shadowed_count(&self) -> usize {
        self.shadowed.iter().filter(|s| **s).count()
    }
}

/// Observe the real scene seen by `camera` under `dome`'s cells, with `strata × strata` shadow rays
/// per traced cell and pixel (`seed` as the bake's), keeping at most `max_pixels`.
pub fn observe(
    camera: &Camera,
    scene: &Scene,
    dome: &Dome,
    strata: u32,
    seed: u64,
    max_pixels: usize,
) -> Observation {
    let _span = tracing::info_span!("observe", cells = dome.len()).entered();
    let (w, h) = camera.size();
    let n = dome.len();
    let stride = ((f64::from(w) * f64::from(h) / f64::from(CANDIDATES))
        .sqrt()
        .ceil() as u32)
        .max(1);
    let ground = cosine_integrals(dome, DVec3::Z);
    let origin = camera.position.as_vec3();
    let grid: Vec<(u32, u32)> = (0..h)
        .step_by(stride as usize)
        .flat_map(|y| (0..w).step_by(stride as usize).map(move |x| (x, y)))
        .collect();
    // (pixel, albedo, transport row, occluded cells, on the ground) of every candidate that sees
    // the real scene.
    type Candidate = (u32, Vec3, Vec<f32>, Vec<u32>, bool);
    let candidates: Vec<Candidate> = grid
        .par_iter()
        .filter_map(|&(x, y)| {
            let index = y * w + x;
            let dir = camera.ray(DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5))?;
            let hit = scene.intersect(origin, dir, false)?;
            if matches!(hit.kind, SurfaceKind::Object(_)) {
                return None;
            }
            let t = point_transport(
                scene,
                dome,
                &ground,
                &hit,
                (strata, None),
                seed,
                u64::from(index),
                None,
            );
            let own;
            let e = if hit.kind == SurfaceKind::Ground {
                &ground
            } else {
                own = cosine_integrals(dome, hit.normal.as_dvec3());
                &own
            };
            let occluded: Vec<u32> = (0..n)
                .filter(|&i| {
                    let free = e[i] * FRAC_1_PI;
                    free > 1e-9 && f64::from(t.without_object[i]) < SHADOWED * free
                })
                .map(|i| i as u32)
                .collect();
            Some((
                index,
                hit.albedo,
                t.without_object,
                occluded,
                hit.kind == SurfaceKind::Ground,
            ))
        })
        .collect();
    let shadowed: Vec<usize> = (0..candidates.len())
        .filter(|&k| !candidates[k].3.is_empty())
        .collect();
    let lit: Vec<usize> = (0..candidates.len())
        .filter(|&k| candidates[k].3.is_empty())
        .collect();
    // Lit pixels: at most half as many as shadowed ones (a third of the set), at least 64.
    let lit_quota = (shadowed.len() / 2).max(64).min(lit.len());
    let mut keep: Vec<usize> = shadowed.clone();
    keep.extend(thin(&lit, lit_quota));
    keep.sort_unstable();
    let keep = thin(&keep, max_pixels.max(1));
    let mut coverage = vec![0u32; n];
    let m = keep.len();
    let mut transport = DMatrix::zeros(m, n);
    for (r, &k) in keep.iter().enumerate() {
        for (c, v) in candidates[k].2.iter().enumerate() {
            transport[(r, c)] = f64::from(*v);
        }
        for &i in &candidates[k].3 {
            coverage[i as usize] += 1;
        }
    }
    Observation {
        width: w,
        height: h,
        pixels: keep.iter().map(|&k| candidates[k].0).collect(),
        albedo: keep.iter().map(|&k| candidates[k].1).collect(),
        shadowed: keep.iter().map(|&k| !candidates[k].3.is_empty()).collect(),
        on_ground: keep.iter().map(|&k| candidates[k].4).collect(),
        transport,
        shadow_coverage: coverage,
    }
}

/// At most `count` of `items`, evenly spaced.
fn thin(items: &[usize], count: usize) -> Vec<usize> {
    if items.len() <= count {
        return items.to_vec();
    }
    (0..count).map(|k| items[k * items.len() / count]).collect()
}
