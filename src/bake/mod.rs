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
    /// Width and height of the image block each storage tile covers, pixels. Default 64 × 32.
    #[serde(default = "BakeSpec::default_tile")]
    pub tile: [u32; 2],
    /// Storage precision. Default f16.
    #[serde(default)]
    pub precision: Precision,
}

impl BakeSpec {
    fn default_strata() -> u32 {
        4
    }
    fn default_tile() -> [u32; 2] {
        [64, 32]
    }
}

impl Default for BakeSpec {
    fn default() -> Self {
        Self {
            strata: Self::default_strata(),
            seed: 0,
            tile: Self::default_tile(),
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

/// The baked frames, in memory. Sets are in row-major pixel order here (the bundle writer reorders
/// them into tiles); per-cell arrays are pixel-major (`object_t[k·cells + i]`).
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
    /// Object pixels (`y·width + x`), row-major.
    pub object_pixels: Vec<u32>,
    /// Their linear albedo.
    pub object_albedo: Vec<[f32; 3]>,
    /// `T°` of object pixels.
    pub object_t: Vec<f32>,
    /// Influence pixels, row-major.
    pub influence_pixels: Vec<u32>,
    /// Their linear albedo.
    pub influence_albedo: Vec<[f32; 3]>,
    /// `Tˢ` of influence pixels: the real scene without the object.
    pub influence_s: Vec<f32>,
    /// `D = Tˢ − T° ≥ 0` of influence pixels: the light the object takes away. Zero wherever the
    /// object blocks nothing, which is most (pixel, cell) pairs.
    pub influence_d: Vec<f32>,
    /// Shadow rays traced.
    pub rays: u64,
    /// Wall-clock seconds of the bake.
    pub seconds: f64,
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
    if spec.tile[0] == 0 || spec.tile[1] == 0 {
        return Err(BakeError::Settings(format!(
            "tile sides must be positive, got {:?}",
            spec.tile
        )));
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
    let mut out = BakedFrames {
        width: w,
        height: h,
        cells: n,
        class_map: vec![PixelClass::Outside as u8; (w * h) as usize],
        object_pixels: Vec::new(),
        object_albedo: Vec::new(),
        object_t: Vec::new(),
        influence_pixels: Vec::new(),
        influence_albedo: Vec::new(),
        influence_s: Vec::new(),
        influence_d: Vec::new(),
        rays: all.iter().map(|p| p.transport.rays).sum(),
        seconds: 0.0,
    };
    for p in &all {
        out.class_map[p.index as usize] = p.class as u8;
        let t = &p.transport;
        if p.class == PixelClass::Object {
            out.object_pixels.push(p.index);
            out.object_albedo.push(p.albedo);
            out.object_t.extend_from_slice(&t.with_object);
        } else {
            out.influence_pixels.push(p.index);
            out.influence_albedo.push(p.albedo);
            out.influence_s.extend_from_slice(&t.without_object);
            out.influence_d.extend(
                t.without_object
                    .iter()
                    .zip(&t.with_object)
                    .map(|(s, o)| (s - o).max(0.0)),
            );
        }
    }
    if out.object_pixels.is_empty() {
        return Err(BakeError::ObjectNotVisible {
            width: w,
            height: h,
            position: camera.position.to_array(),
        });
    }
    out.seconds = start.elapsed().as_secs_f64();
    tracing::info!(
        object = out.object_pixels.len(),
        influence = out.influence_pixels.len(),
        rays = out.rays,
        seconds = out.seconds,
        "bake done"
    );
    Ok(out)
}
