//! The offline bake: reference frames `O_i` (with the virtual object) and `S_i` (without it) for every
//! cell of the dome, from the real camera's viewpoint, over the influence region only.
//!
//! Each pixel's primary ray goes through the real camera model, distortion included. Its pixel is
//! - an **object pixel** if the ray hits the virtual object first: `O_i` is stored, `S_i` never used;
//! - an **influence pixel** if it hits the real scene and some shadow ray from there is blocked by the
//!   object (so `O_i ≠ S_i` for some cell): both are stored;
//! - otherwise nothing is stored: there `O_i = S_i` and the composite is the camera frame.
//!
//! Frames are stored as scalar transport `T_i` plus one albedo plane (`O_i = ρ·T°_i`), which is exact
//! for Lambertian direct light with white cells and reads a third of the bytes of RGB frames.

mod transport;

pub use transport::{PointTransport, cells_to_trace, cosine_integrals, point_transport};

use crate::dome::Dome;
use crate::scene::{Camera, Scene, SurfaceKind};
use glam::{DVec2, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Storage precision of the reference frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// IEEE half floats with a scale per (tile, cell), so small values stay in f16's normal range.
    #[default]
    F16,
    /// IEEE single floats.
    F32,
}

/// The `[bake]` section of a pipeline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BakeSpec {
    /// `k`: each traced cell is sampled on a `k × k` jittered grid. Default 4.
    #[serde(default = "BakeSpec::default_strata")]
    pub strata: u32,
    /// Seed of the jitter.
    #[serde(default)]
    pub seed: u64,
    /// Pixels per storage tile. Default 2048.
    #[serde(default = "BakeSpec::default_tile")]
    pub tile_pixels: u32,
    /// Storage precision. Default f16.
    #[serde(default)]
    pub precision: Precision,
}

impl BakeSpec {
    fn default_strata() -> u32 {
        4
    }
    fn default_tile() -> u32 {
        2048
    }
}

impl Default for BakeSpec {
    fn default() -> Self {
        Self {
            strata: Self::default_strata(),
            seed: 0,
            tile_pixels: Self::default_tile(),
            precision: Precision::F16,
        }
    }
}

/// Errors of the bake.
#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    /// No pixel sees the virtual object.
    #[error(
        "the camera does not see the virtual object: none of its {width}x{height} pixels hits it \
         (camera at {position:?}); check [camera.pose] and the object's position"
    )]
    ObjectNotVisible {
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Camera centre.
        position: [f64; 3],
    },
    /// Bad settings.
    #[error("[bake] {0}")]
    Settings(String),
}

/// Class of a pixel in the region map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum PixelClass {
    /// Not influenced: the composite is the camera frame.
    Outside = 0,
    /// Real surface that the object changes (shadows).
    Influence = 1,
    /// The virtual object.
    Object = 2,
}

/// The baked frames, in memory, pixel-major (`o[k·n + i]` is `T°_i` of O-set pixel `k`).
#[derive(Debug, Clone, PartialEq)]
pub struct BakedFrames {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Number of cells.
    pub cells: usize,
    /// Per pixel, a [`PixelClass`] as u8, row-major.
    pub class_map: Vec<u8>,
    /// Pixel indices (`y·width + x`) of the O set: object pixels in row order, then influence pixels.
    pub o_pixels: Vec<u32>,
    /// How many of `o_pixels` are object pixels (they come first).
    pub object_pixels: usize,
    /// Linear albedo of each O-set pixel.
    pub albedo: Vec<[f32; 3]>,
    /// `T°`, O-set pixel-major.
    pub o: Vec<f32>,
    /// `Tˢ` of the influence pixels (the O set's tail), pixel-major.
    pub s: Vec<f32>,
    /// Shadow rays traced.
    pub rays: u64,
    /// Wall-clock seconds of the bake.
    pub seconds: f64,
}

impl BakedFrames {
    /// Influence pixels (the S set).
    pub fn influence_pixels(&self) -> usize {
        self.o_pixels.len() - self.object_pixels
    }
}

struct PixelResult {
    index: u32,
    class: PixelClass,
    albedo: [f32; 3],
    transport: PointTransport,
}

/// Bake `scene` seen by `camera` under every cell of `dome`. `progress` is called with the number of
/// rows finished so far (from any thread).
///
/// # Errors
/// [`BakeError`] when the camera sees no part of the object or the settings are unusable.
pub fn bake(
    camera: &Camera,
    scene: &Scene,
    dome: &Dome,
    spec: &BakeSpec,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<BakedFrames, BakeError> {
    let _span = tracing::info_span!("bake", cells = dome.len()).entered();
    if spec.strata == 0 || spec.strata > 64 {
        return Err(BakeError::Settings(format!(
            "strata must be in 1..=64, got {}",
            spec.strata
        )));
    }
    if spec.tile_pixels == 0 {
        return Err(BakeError::Settings("tile_pixels must be positive".into()));
    }
    let start = Instant::now();
    let (w, h) = camera.size();
    let ground = cosine_integrals(dome, DVec3::Z);
    let origin = camera.position.as_vec3();
    let done = AtomicU64::new(0);
    let rows: Vec<Vec<PixelResult>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut row = Vec::new();
            for x in 0..w {
                let index = y * w + x;
                let centre = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let Some(dir) = camera.ray(centre) else {
                    continue;
                };
                let Some(hit) = scene.intersect(origin, dir, true) else {
                    continue;
                };
                let t = point_transport(
                    scene,
                    dome,
                    &ground,
                    &hit,
                    spec.strata,
                    spec.seed,
                    u64::from(index),
                );
                let class = match hit.kind {
                    SurfaceKind::Object(_) => PixelClass::Object,
                    _ if t.influenced => PixelClass::Influence,
                    _ => continue,
                };
                row.push(PixelResult {
                    index,
                    class,
                    albedo: hit.albedo.to_array(),
                    transport: t,
                });
            }
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            row
        })
        .collect();
    let all: Vec<PixelResult> = rows.into_iter().flatten().collect();
    let n = dome.len();
    let mut class_map = vec![PixelClass::Outside as u8; (w * h) as usize];
    let (objects, influence): (Vec<&PixelResult>, Vec<&PixelResult>) =
        all.iter().partition(|p| p.class == PixelClass::Object);
    if objects.is_empty() {
        return Err(BakeError::ObjectNotVisible {
            width: w,
            height: h,
            position: camera.position.to_array(),
        });
    }
    let mut out = BakedFrames {
        width: w,
        height: h,
        cells: n,
        class_map: Vec::new(),
        o_pixels: Vec::with_capacity(all.len()),
        object_pixels: objects.len(),
        albedo: Vec::with_capacity(all.len()),
        o: Vec::with_capacity(all.len() * n),
        s: Vec::with_capacity(influence.len() * n),
        rays: all.iter().map(|p| p.transport.rays).sum(),
        seconds: 0.0,
    };
    for p in objects.iter().chain(influence.iter()) {
        class_map[p.index as usize] = p.class as u8;
        out.o_pixels.push(p.index);
        out.albedo.push(p.albedo);
        out.o.extend_from_slice(&p.transport.with_object);
    }
    for p in &influence {
        out.s.extend_from_slice(&p.transport.without_object);
    }
    out.class_map = class_map;
    out.seconds = start.elapsed().as_secs_f64();
    tracing::info!(
        object = out.object_pixels,
        influence = out.influence_pixels(),
        rays = out.rays,
        seconds = out.seconds,
        "bake done"
    );
    Ok(out)
}
