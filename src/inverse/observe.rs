//! Which camera pixels the light is solved from, and their transport `T_ji` (once per scene).
//!
//! Candidates are the camera's pixels on a grid (at most [`CANDIDATES`] of them) that see the real
//! scene: the ground or a real occluder's proxy (the virtual object is not in the camera image). A
//! candidate is *shadowed* when some cell reaches it at under [`SHADOWED`] of its unoccluded
//! transport `E_i(n)/π`: only those tell cells apart. All shadowed candidates are kept, and lit ones
//! up to a third of the set (they fix the total light: an unoccluded pixel sees every cell alike);
//! past `max_pixels` the set is thinned evenly.
//!
//! With bounces (`[bake] bounces`, [`observe_bounced`]) each kept pixel's transport is the bake's
//! own, direct light plus the light bounced off the real scene (`T_ji + I_ji^c`, RGB: a red wall's
//! bounced light is red), computed by the bake's estimator ([`bounced_transport`]) with the bake's
//! seed, pixel index and settings: what the solve explains is then the light the bundle's frames
//! add again in the composite, not more sky light standing in for the bounced part.
//!
//! `shadow_coverage[i]` counts the kept pixels from which cell `i` is occluded: a cell covered by
//! none is *unobservable from these shadows* — only its share of the total light is known, and the
//! regularizer ([`super::regularize`]) gives it its neighbours' light.

use crate::dome::Dome;
use crate::scene::{Camera, Scene, SurfaceKind, SurfacePoint};
use crate::transport::bounce::{BounceSettings, bounced_transport};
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
    /// The surface point each observed pixel sees (for the transport of sources off the dome:
    /// a sun searched for, [`super::ShadowLight::estimate_with_suns`]).
    pub points: Vec<SurfacePoint>,
    /// `T_ji`, one row per pixel, one column per cell: the direct light.
    pub transport: DMatrix<f64>,
    /// With bounces: per channel, the whole transport `T_ji + I_ji^c` (direct and bounced), as
    /// the bundle's frames hold it; `None` for direct light only.
    pub bounced: Option<Box<[DMatrix<f64>; 3]>>,
    /// The bounces the transport was computed with (`bounces = 0`: direct only).
    pub bounce: BounceSettings,
    /// Per cell: observed pixels from which it is occluded.
    pub shadow_coverage: Vec<u32>,
    /// Shadow rays per side of each cell's strata, as the bake's.
    pub strata: u32,
    /// The bake's seed (the strata's jitter).
    pub seed: u64,
}

impl Observation {
    /// The observed pixels that fix an albedo fit's scale ([`super::albedo::fit_albedo`]): those
    /// on the ground, or every one when none is. Not the proxies': their faces alone see the low
    /// cells, so a clip leaves their albedo to drift with those cells' light.
    pub fn scale_pixels(&self) -> Vec<usize> {
        let ground: Vec<usize> = (0..self.pixels.len())
            .filter(|&j| self.on_ground[j])
            .collect();
        if ground.is_empty() {
            (0..self.pixels.len()).collect()
        } else {
            ground
        }
    }

    /// The scene model's mean albedo over [`Self::scale_pixels`].
    pub fn scale_albedo(&self) -> Vec3 {
        let at = self.scale_pixels();
        at.iter().map(|&j| self.albedo[j]).sum::<Vec3>() / at.len().max(1) as f32
    }

    /// Cells no observed pixel sees occluded.
    pub fn unobservable(&self) -> Vec<u32> {
        (0..self.shadow_coverage.len() as u32)
            .filter(|&i| self.shadow_coverage[i as usize] == 0)
            .collect()
    }

    /// The transport channel `c` is solved with: the direct `T`, or with bounces `T + I^c`.
    pub fn transport_of(&self, c: usize) -> &DMatrix<f64> {
        match &self.bounced {
            Some(t) => &t[c],
            None => &self.transport,
        }
    }

    /// Observed pixels in a real shadow.
    pub fn shadowed_count(&self) -> usize {
        self.shadowed.iter().filter(|s| **s).count()
    }
}

/// A candidate pixel that sees the real scene: its index, albedo, transport row, the cells it is
/// occluded from, whether it is on the ground, and its surface point.
type Candidate = (u32, Vec3, Vec<f32>, Vec<u32>, bool, SurfacePoint);

/// How the candidates' transport is computed: the scene and the bake's sampling.
struct Observer<'a> {
    camera: &'a Camera,
    scene: &'a Scene,
    dome: &'a Dome,
    ground: Vec<f64>,
    strata: u32,
    seed: u64,
    bounce: BounceSettings,
}

impl Observer<'_> {
    /// Pixel `(x, y)` as a candidate, if it sees the real scene.
    fn candidate(&self, x: u32, y: u32) -> Option<Candidate> {
        let (w, _) = self.camera.size();
        let index = y * w + x;
        let origin = self.camera.position.as_vec3();
        let dir = self
            .camera
            .ray(DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5))?;
        let hit = self.scene.intersect(origin, dir, false)?;
        if matches!(hit.kind, SurfaceKind::Object(_)) {
            return None;
        }
        let t = point_transport(
            self.scene,
            self.dome,
            &self.ground,
            &hit,
            (self.strata, None),
            self.seed,
            u64::from(index),
            None,
        );
        let own;
        let e = if hit.kind == SurfaceKind::Ground {
            &self.ground
        } else {
            own = cosine_integrals(self.dome, hit.normal.as_dvec3());
            &own
        };
        let occluded: Vec<u32> = (0..self.dome.len())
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
            hit,
        ))
    }
}

impl Observer<'_> {
    /// The whole RGB transport `T + I^c` (index `3i + c`) of candidate `c`'s point, with the
    /// bake's bounce estimator, seed and pixel index; its direct part computed again (the
    /// transport is deterministic) so that a candidate need not keep both worlds.
    fn bounced(&self, c: &Candidate) -> Vec<f32> {
        let direct = point_transport(
            self.scene,
            self.dome,
            &self.ground,
            &c.5,
            (self.strata, None),
            self.seed,
            u64::from(c.0),
            None,
        );
        bounced_transport(
            self.scene,
            self.dome,
            &self.ground,
            &c.5,
            &direct,
            self.bounce,
            self.seed,
            u64::from(c.0),
            true,
        )
        .without_object
    }
}

/// Direct light only: no bounces.
pub const DIRECT_ONLY: BounceSettings = BounceSettings {
    bounces: 0,
    samples: 0,
    batch: 1,
    tolerance: 0.0,
    secondary_strata: 1,
};

/// Observe the real scene seen by `camera` under `dome`'s cells, with `strata × strata` shadow rays
/// per traced cell and pixel (`seed` as the bake's), keeping at most `max_pixels`; direct light
/// only.
pub fn observe(
    camera: &Camera,
    scene: &Scene,
    dome: &Dome,
    strata: u32,
    seed: u64,
    max_pixels: usize,
) -> Observation {
    observe_bounced(camera, scene, dome, (strata, seed), DIRECT_ONLY, max_pixels)
}

/// [`observe`] with the transport of a bundle baked with `bounce` (its `[bake]` settings): each
/// kept pixel's direct and bounced light per channel ([`Observation::bounced`]).
pub fn observe_bounced(
    camera: &Camera,
    scene: &Scene,
    dome: &Dome,
    (strata, seed): (u32, u64),
    bounce: BounceSettings,
    max_pixels: usize,
) -> Observation {
    let _span = tracing::info_span!("observe", cells = dome.len()).entered();
    let (w, h) = camera.size();
    let n = dome.len();
    let stride = ((f64::from(w) * f64::from(h) / f64::from(CANDIDATES))
        .sqrt()
        .ceil() as u32)
        .max(1);
    let observer = Observer {
        camera,
        scene,
        dome,
        ground: cosine_integrals(dome, DVec3::Z),
        strata,
        seed,
        bounce,
    };
    let grid: Vec<(u32, u32)> = (0..h)
        .step_by(stride as usize)
        .flat_map(|y| (0..w).step_by(stride as usize).map(move |x| (x, y)))
        .collect();
    let candidates: Vec<Candidate> = grid
        .par_iter()
        .filter_map(|&(x, y)| observer.candidate(x, y))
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
    let mut obs = Observation {
        width: w,
        height: h,
        pixels: Vec::new(),
        albedo: Vec::new(),
        shadowed: Vec::new(),
        on_ground: Vec::new(),
        points: Vec::new(),
        transport: DMatrix::zeros(0, n),
        bounced: (bounce.bounces > 0)
            .then(|| Box::new(std::array::from_fn(|_| DMatrix::zeros(0, n)))),
        bounce,
        shadow_coverage: vec![0u32; n],
        strata,
        seed,
    };
    let mut candidates: Vec<Option<Candidate>> = candidates.into_iter().map(Some).collect();
    obs.push(
        keep.iter().filter_map(|&k| candidates[k].take()).collect(),
        &observer,
    );
    obs
}

impl Observation {
    /// Append `more` candidates' rows (with bounces, their bounced transport from `observer`).
    fn push(&mut self, more: Vec<Candidate>, observer: &Observer) {
        let (m0, n) = (self.pixels.len(), self.transport.ncols());
        if let Some(rgb) = self.bounced.as_deref_mut() {
            let rows: Vec<Vec<f32>> = more.par_iter().map(|c| observer.bounced(c)).collect();
            for (ch, t) in rgb.iter_mut().enumerate() {
                let mut grown = DMatrix::zeros(m0 + more.len(), n);
                grown.view_mut((0, 0), (m0, n)).copy_from(t);
                for (r, row) in rows.iter().enumerate() {
                    for i in 0..n {
                        grown[(m0 + r, i)] = f64::from(row[3 * i + ch]);
                    }
                }
                *t = grown;
            }
        }
        let mut transport = DMatrix::zeros(m0 + more.len(), n);
        transport
            .view_mut((0, 0), (m0, n))
            .copy_from(&self.transport);
        for (r, c) in more.into_iter().enumerate() {
            for (i, v) in c.2.iter().enumerate() {
                transport[(m0 + r, i)] = f64::from(*v);
            }
            for &i in &c.3 {
                self.shadow_coverage[i as usize] += 1;
            }
            self.pixels.push(c.0);
            self.albedo.push(c.1);
            self.shadowed.push(!c.3.is_empty());
            self.on_ground.push(c.4);
            self.points.push(c.5);
        }
        self.transport = transport;
    }

    /// Observe `pixels` too (image indices; those already observed or not of the real scene are
    /// skipped), with the sampling the observation was made with: the light from shadows adds the
    /// pixels along a sun's shadow edge this way, where the grid of [`observe`] is too coarse to
    /// place it. Returns how many were added.
    pub fn extend_with(
        &mut self,
        camera: &Camera,
        scene: &Scene,
        dome: &Dome,
        pixels: &[u32],
    ) -> usize {
        let observer = Observer {
            camera,
            scene,
            dome,
            ground: cosine_integrals(dome, DVec3::Z),
            strata: self.strata,
            seed: self.seed,
            bounce: self.bounce,
        };
        let have: std::collections::HashSet<u32> = self.pixels.iter().copied().collect();
        let w = self.width;
        let more: Vec<Candidate> = pixels
            .par_iter()
            .filter(|p| !have.contains(p))
            .filter_map(|&p| observer.candidate(p % w, p / w))
            .collect();
        let added = more.len();
        self.push(more, &observer);
        added
    }
}

/// At most `count` of `items`, evenly spaced.
fn thin(items: &[usize], count: usize) -> Vec<usize> {
    if items.len() <= count {
        return items.to_vec();
    }
    (0..count).map(|k| items[k * items.len() / count]).collect()
}
