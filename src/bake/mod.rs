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
//! for Lambertian direct light with white cells and reads a third of the bytes of RGB frames. With
//! `bounces > 0` ([`bounce`]) light reflected off coloured surfaces has a colour of its own: the
//! transport is RGB (three planes per cell), `O_i = ρ ⊙ T°_i` still.
//!
//! With bounces the object also changes real surfaces it does not shade — it reflects light onto
//! them (`D < 0`) — so an influence pixel is one where a shadow ray was blocked by the object, or
//! where the object changes the pixel's light under uniform sky by at least [`MIN_BOUNCE_CHANGE`]
//! (`Σ|Tˢ − T°| / ΣTˢ`). Points whose view of the object is too small for that
//! ([`bounce::object_reflection_bound`]) are not sampled at all.

pub use crate::transport::bounce;
pub mod fine_where;

pub use crate::transport::{PointTransport, cells_to_trace, cosine_integrals, point_transport};
pub use bounce::{BounceSettings, RgbTransport, bounced_transport};
pub use fine_where::{FineRegion, refined_cells};

pub use crate::bundle::{BakedFrames, PixelClass, Precision};
use crate::bundle::{EncodedSet, Shard};
use crate::dome::{Dome, NestedDome};
use crate::scene::{Camera, Scene, SurfaceKind};
use glam::{DVec2, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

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
    /// Also bake a fine level: every dome cell split `k × k` (e.g. 100 cells × 8² = 6400). Sources
    /// are then the coarse cells (exact sums of their children) followed by the fine cells; `strata`
    /// applies per fine cell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fine_split: Option<u32>,
    /// With `fine_split`: keep the fine level only where a small bright source can be (a sun's
    /// path, lamps; see [`fine_where`]). Elsewhere a coarse cell is traced on its own, with half the
    /// fine level's strata per side (a quarter of its rays), and its children have no frames.
    /// Default: everywhere.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fine_where: Vec<FineRegion>,
    /// Strata where the penumbra is: a traced cell whose `strata × strata` samples are neither all
    /// visible nor all blocked (with or without the object) is sampled again on a
    /// `penumbra_strata × penumbra_strata` grid, whose estimate replaces the first; e.g.
    /// `strata = 2, penumbra_strata = 4` is 4×4 where a shadow edge crosses the cell and 2×2
    /// elsewhere. Off when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub penumbra_strata: Option<u32>,
    /// Diffuse interreflection: bounces after the direct light (0, the default: direct only). With
    /// bounces the frames are RGB (three planes per cell). On a nested dome (`fine_split`) the
    /// bounced light is baked on the coarse cells only, as sources of their own
    /// ([`crate::bundle::NestedMeta::bounce`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub bounces: u32,
    /// Most paths per pixel of the bounces, in batches of 16 (half towards the object, half
    /// cosine-weighted). Default 256.
    #[serde(
        default = "BakeSpec::default_bounce_samples",
        skip_serializing_if = "BakeSpec::is_default_bounce_samples"
    )]
    pub bounce_samples: u32,
    /// A pixel's bounces stop once every plane's standard error (from the spread of its batches)
    /// is within this fraction of the plane's light plus the mean plane's
    /// ([`bounce::bounced_transport`]); 0: always `bounce_samples` paths. Default 0.005.
    #[serde(
        default = "BakeSpec::default_bounce_tolerance",
        skip_serializing_if = "BakeSpec::is_default_bounce_tolerance"
    )]
    pub bounce_tolerance: f32,
    /// With bounces on a nested dome: replace the bounce sources (one per coarse cell) by the
    /// fewest frames of their low-rank basis whose relative residual is at most this fraction
    /// ([`crate::bundle::compress_bounce`]; e.g. 0.03), so that an update blends those instead of
    /// one bounce frame per coarse cell. 0, the default: one per coarse cell.
    #[serde(default, skip_serializing_if = "is_zero_f32")]
    pub bounce_basis: f32,
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

fn is_zero_f32(v: &f32) -> bool {
    *v == 0.0
}

/// The object's change to a real surface's light (relative, uniform sky) from which a pixel that
/// no shadow ray of the object reaches is still stored: 2⁻⁹ ≈ 0.2 %, half the band of gains that
/// change no 8-bit code ([`crate::composite::GAIN_ONE`]'s, about ±0.44 %).
pub const MIN_BOUNCE_CHANGE: f64 = 1.0 / 512.0;

/// Paths per batch of a pixel's bounces: 8 towards the object, 8 cosine-weighted.
pub const BOUNCE_BATCH: u32 = 16;

impl BakeSpec {
    fn default_strata() -> u32 {
        4
    }
    fn default_tile() -> [u32; 2] {
        [64, 32]
    }
    fn default_bounce_samples() -> u32 {
        256
    }
    fn is_default_bounce_samples(v: &u32) -> bool {
        *v == Self::default_bounce_samples()
    }
    fn default_bounce_tolerance() -> f32 {
        0.005
    }
    fn is_default_bounce_tolerance(v: &f32) -> bool {
        *v == Self::default_bounce_tolerance()
    }
    /// The bounce settings: one jittered ray per traced cell at a path vertex (the average over
    /// the paths smooths what one ray leaves; a vertex costs a sixteenth of a pixel at
    /// `strata = 4`).
    pub fn bounce_settings(&self) -> BounceSettings {
        BounceSettings {
            bounces: self.bounces,
            samples: self.bounce_samples,
            batch: BOUNCE_BATCH,
            tolerance: self.bounce_tolerance,
            secondary_strata: 1,
        }
    }
}

impl crate::bundle::BakeRecord for BakeSpec {
    fn precision(&self) -> Precision {
        self.precision
    }
    fn tile(&self) -> [u32; 2] {
        self.tile
    }
    fn fine_split(&self) -> Option<u32> {
        self.fine_split
    }
}

impl Default for BakeSpec {
    fn default() -> Self {
        Self {
            strata: Self::default_strata(),
            seed: 0,
            tile: Self::default_tile(),
            precision: Precision::F16,
            fine_split: None,
            fine_where: Vec::new(),
            penumbra_strata: None,
            bounces: 0,
            bounce_samples: Self::default_bounce_samples(),
            bounce_tolerance: Self::default_bounce_tolerance(),
            bounce_basis: 0.0,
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
    /// An object part with a glossy lobe: the cell frames hold diffuse transport.
    #[error(
        "object part {part:?} has a specular lobe, which a bundle's cell frames cannot hold (they \
         store diffuse transport, O_i = ρ·T_i). Capture its harmonic images instead — `relight \
         sample rig PIPELINE --band 8 -o rig/`, then `relight sample harmonics rig/ --band 8 -o \
         object.harm.exr` — and set [object] harmonics = \"object.harm.exr\": the bundle then \
         carries the object's shadows and the harmonic images its appearance"
    )]
    Glossy {
        /// The part.
        part: String,
    },
}

/// Prefix the fine transport with each coarse cell's, the exact sum of its children's (linearity).
/// Seed offset of the coarse cells traced on their own, so their jitter differs from the children's.
const COARSE_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

/// A nested point's sources: coarse cells (sums of their children, or `own` transport where the
/// fine level is not kept), then the fine cells.
fn with_coarse_sums(
    nd: &NestedDome,
    t: PointTransport,
    own: Option<PointTransport>,
) -> PointTransport {
    let expand = |fine: &[f32], own: Option<&[f32]>| -> Vec<f32> {
        let coarse = (0..nd.coarse().len() as u32).map(|c| match own {
            Some(o) if !nd.is_refined(c) => o[c as usize],
            _ => nd
                .children(c)
                .iter()
                .map(|&f| fine[f as usize])
                .sum::<f32>(),
        });
        coarse.chain(fine.iter().copied()).collect()
    };
    PointTransport {
        with_object: expand(
            &t.with_object,
            own.as_ref().map(|o| o.with_object.as_slice()),
        ),
        without_object: expand(
            &t.without_object,
            own.as_ref().map(|o| o.without_object.as_slice()),
        ),
        influenced: t.influenced || own.as_ref().is_some_and(|o| o.influenced),
        rays: t.rays + own.as_ref().map_or(0, |o| o.rays),
    }
}

/// The coarse cells' part of a nested point's direct transport (its first `nc` sources: the
/// coarse sums), from which [`bounced_transport`] estimates the bounce sources.
fn coarse_part(direct: &PointTransport, nc: usize) -> PointTransport {
    PointTransport {
        with_object: direct.with_object[..nc].to_vec(),
        without_object: direct.without_object[..nc].to_vec(),
        influenced: direct.influenced,
        rays: 0,
    }
}

/// The RGB transport of a nested point with bounces: its direct sources (`direct`: coarse sums,
/// then fine cells) with their three planes alike, then one source per coarse cell holding only
/// that cell's bounced light, `B_P = F_P − T⁰_P` — `coarse`, [`bounced_transport`] over the
/// coarse dome, less the direct light it starts from. Bounced light has passed through a diffuse
/// reflection and varies slowly with the light's direction, so it is estimated on the coarse
/// cells only: its paths' vertices trace `nc` rays, not `nf`, and the bundle stores `nc` dense RGB
/// frames of it, not `nf`.
fn with_bounce_sources(direct: &PointTransport, coarse: &RgbTransport) -> RgbTransport {
    let nc = coarse.with_object.len() / 3;
    let world = |all: &[f32], full: &[f32]| -> Vec<f32> {
        let mut out: Vec<f32> = all.iter().flat_map(|&v| [v; 3]).collect();
        out.extend(
            full.iter()
                .zip(all[..nc].iter().flat_map(|&v| [v; 3]))
                .map(|(f, d)| f - d),
        );
        out
    };
    RgbTransport {
        with_object: world(&direct.with_object, &coarse.with_object),
        without_object: if coarse.without_object.is_empty() {
            Vec::new()
        } else {
            world(&direct.without_object, &coarse.without_object)
        },
        rays: coarse.rays,
        paths: coarse.paths,
    }
}

/// A tile's `D` plane whose every value is within this fraction of the same pixel's `Tˢ` plane
/// is stored as zero (with bounces): the object's faint reflected light on far floor, which bounce
/// noise would otherwise make a dense plane. Under any light `r ≥ 0` that moves `D` by at most
/// `ε·Σ r_i Tˢ_i = ε·S`, so the ratio `1 − D/S` by at most `ε` = 2⁻¹⁰ ≈ 0.1 %, under a fifth of the
/// gain map's level step (0.51 %).
pub const FAINT_SHADOW: f32 = 1.0 / 1024.0;

/// Zero the planes of a tile's `D` values (`planes` per pixel, pixel-major) that are faint
/// against the same pixels' `Tˢ` values ([`FAINT_SHADOW`]).
fn drop_faint_planes(shadow: &mut [f32], without_object: &[f32], planes: usize) {
    let pixels = shadow.len() / planes.max(1);
    for p in 0..planes {
        let faint = (0..pixels)
            .all(|k| shadow[k * planes + p].abs() <= FAINT_SHADOW * without_object[k * planes + p]);
        if faint {
            for k in 0..pixels {
                shadow[k * planes + p] = 0.0;
            }
        }
    }
}

/// Image blocks (tiles) of a bake, in storage order.
pub fn blocks(width: u32, height: u32, tile: [u32; 2]) -> Vec<(u32, u32)> {
    let (bw, bh) = (tile[0].max(1), tile[1].max(1));
    (0..height)
        .step_by(bh as usize)
        .flat_map(|y| (0..width).step_by(bw as usize).map(move |x| (x, y)))
        .collect()
}

/// One block's pixels and encoded planes.
struct BlockResult {
    pixels: Vec<(u32, PixelClass)>,
    object_albedo: Vec<[f32; 3]>,
    influence_albedo: Vec<[f32; 3]>,
    sets: [EncodedSet; 3],
    rays: u64,
}

/// The settings a bake can use, and a scene it can bake (no glossy part: a bundle holds diffuse
/// transport only).
fn check_spec(scene: &Scene, dome: &Dome, spec: &BakeSpec) -> Result<(), BakeError> {
    if let Some(part) = scene.glossy_part() {
        return Err(BakeError::Glossy { part: part.into() });
    }
    if spec.strata == 0 || spec.strata > 64 {
        return Err(BakeError::Settings(format!(
            "strata must be in 1..=64, got {}",
            spec.strata
        )));
    }
    if let Some(p) = spec.penumbra_strata
        && (p <= spec.strata || p > 64)
    {
        return Err(BakeError::Settings(format!(
            "penumbra_strata must be above strata ({}) and at most 64, got {p}",
            spec.strata
        )));
    }
    if spec.bounces > 4 {
        return Err(BakeError::Settings(format!(
            "bounces must be in 0..=4, got {}",
            spec.bounces
        )));
    }
    if spec.bounces > 0 && !(1..=4096).contains(&spec.bounce_samples) {
        return Err(BakeError::Settings(format!(
            "bounce_samples must be in 1..=4096, got {}",
            spec.bounce_samples
        )));
    }
    if !(0.0..=1.0).contains(&spec.bounce_tolerance) {
        return Err(BakeError::Settings(format!(
            "bounce_tolerance must be a fraction in 0..=1, got {}",
            spec.bounce_tolerance
        )));
    }
    if !(0.0..1.0).contains(&spec.bounce_basis) {
        return Err(BakeError::Settings(format!(
            "bounce_basis must be a residual fraction in 0..1 (0: off, e.g. 0.03), got {}",
            spec.bounce_basis
        )));
    }
    if spec.bounce_basis > 0.0 && (spec.bounces == 0 || spec.fine_split.is_none()) {
        return Err(BakeError::Settings(format!(
            "bounce_basis = {} compresses the bounce sources of a nested dome: it needs bounces \
             > 0 and fine_split",
            spec.bounce_basis
        )));
    }
    if spec.bounce_basis > 0.0 && dome.len() > crate::bundle::MAX_BASIS_CELLS {
        return Err(BakeError::Settings(format!(
            "bounce_basis on {} coarse cells: at most {} (the basis is an eigen-decomposition \
             of their n × n Gram matrix)",
            dome.len(),
            crate::bundle::MAX_BASIS_CELLS
        )));
    }
    if spec.tile[0] == 0 || spec.tile[1] == 0 {
        return Err(BakeError::Settings(format!(
            "tile sides must be positive, got {:?}",
            spec.tile
        )));
    }
    Ok(())
}

/// The nested dome `spec` asks for (`fine_split`), its fine level kept where `fine_where` says.
fn nested_dome(dome: &Dome, spec: &BakeSpec) -> Result<Option<NestedDome>, BakeError> {
    let nested = match spec.fine_split {
        Some(k) if (1..=64).contains(&k) => {
            Some(NestedDome::new(dome.spec(), k).map_err(|e| BakeError::Settings(e.to_string()))?)
        }
        Some(k) => {
            return Err(BakeError::Settings(format!(
                "fine_split must be in 1..=64, got {k}"
            )));
        }
        None => None,
    };
    if nested.is_none() && !spec.fine_where.is_empty() {
        return Err(BakeError::Settings(
            "fine_where says where to keep a fine level, but there is none: set fine_split too"
                .into(),
        ));
    }
    for r in &spec.fine_where {
        r.check()
            .map_err(|why| BakeError::Settings(format!("fine_where: {why}")))?;
    }
    Ok(nested.map(|nd| {
        let refined = refined_cells(&nd, &spec.fine_where);
        nd.with_refined(refined)
    }))
}

/// What every pixel of a bake shares: the scene, the dome traced and its cosine integrals, the
/// coarse cells traced on their own where the fine level is not kept, and the sources' layout.
struct BakeContext<'a> {
    camera: &'a Camera,
    /// The camera's position, where every pixel's ray starts.
    origin: glam::Vec3,
    scene: &'a Scene,
    dome: &'a Dome,
    spec: &'a BakeSpec,
    nested: Option<&'a NestedDome>,
    /// The finest level, whose transport is computed (coarse frames of a nested bake are its
    /// exact sums).
    traced: &'a Dome,
    ground: Vec<f64>,
    coarse_ground: Vec<f64>,
    /// Where the fine level is not kept: the fine cells traced, the coarse cells traced on their
    /// own, and their strata (half the strata per side of its children's together: a quarter of
    /// the rays).
    masks: Option<(Vec<bool>, Vec<bool>, u32)>,
    /// With bounces on a nested dome: one source of bounced light per coarse cell.
    coarse_bounce: bool,
    bounces: BounceSettings,
    /// Sources: the cells (coarse, then fine), then the bounce sources.
    sources: usize,
    /// Planes per source: 3 with bounces (RGB transport), else 1.
    channels: u32,
}

impl<'a> BakeContext<'a> {
    fn new(
        camera: &'a Camera,
        scene: &'a Scene,
        dome: &'a Dome,
        spec: &'a BakeSpec,
        nested: Option<&'a NestedDome>,
    ) -> Self {
        let traced = nested.map_or(dome, |n| n.fine());
        let masks = nested
            .filter(|nd| nd.refined_count() < nd.coarse().len())
            .map(|nd| {
                let fine: Vec<bool> = (0..nd.fine().len() as u32)
                    .map(|f| nd.is_refined(nd.parent(f)))
                    .collect();
                let coarse: Vec<bool> = (0..nd.coarse().len() as u32)
                    .map(|c| !nd.is_refined(c))
                    .collect();
                let coarse_strata = (spec.strata * nd.split()).div_ceil(2).max(1);
                (fine, coarse, coarse_strata)
            });
        let coarse_bounce = nested.is_some() && spec.bounces > 0;
        let sources = dome.len()
            + nested.map_or(0, |nd| nd.fine().len())
            + if coarse_bounce { dome.len() } else { 0 };
        let bounces = spec.bounce_settings();
        Self {
            camera,
            origin: camera.position.as_vec3(),
            scene,
            dome,
            spec,
            nested,
            traced,
            ground: cosine_integrals(traced, DVec3::Z),
            coarse_ground: cosine_integrals(dome, DVec3::Z),
            masks,
            coarse_bounce,
            channels: if bounces.bounces > 0 { 3 } else { 1 },
            bounces,
            sources,
        }
    }

    /// The block at `(bx, by)`: its pixels in row order, classified, their transport encoded.
    fn block(&self, bx: u32, by: u32) -> BlockResult {
        let spec = self.spec;
        let (w, h) = self.camera.size();
        let [bw, bh] = spec.tile;
        let mut pixels = Vec::new();
        // The block's transport, pixel-major, `planes` values a pixel: object pixels' `T°`,
        // influence pixels' `Tˢ` and `T°` (made `D = Tˢ − T°` in place).
        let (mut object, mut unshadowed, mut shadow) = (Vec::new(), Vec::new(), Vec::new());
        let (mut object_albedo, mut influence_albedo) = (Vec::new(), Vec::new());
        let mut rays = 0;
        for y in by..(by + bh).min(h) {
            for x in bx..(bx + bw).min(w) {
                let index = y * w + x;
                let (seen, r) = self.pixel(index, x, y);
                rays += r;
                let Some((class, with_object, without_object, albedo)) = seen else {
                    continue;
                };
                pixels.push((index, class));
                if class == PixelClass::Object {
                    object.extend_from_slice(&with_object);
                    object_albedo.push(albedo);
                } else {
                    unshadowed.extend_from_slice(&without_object);
                    shadow.extend_from_slice(&with_object);
                    influence_albedo.push(albedo);
                }
            }
        }
        let (n, channels) = (self.sources, self.channels);
        let bounces = self.bounces;
        let mut sets: [EncodedSet; 3] = Default::default();
        let planes = n * channels as usize;
        if !object.is_empty() {
            sets[0].push_tile(&object, planes, channels as usize, spec.precision);
        }
        if !unshadowed.is_empty() {
            sets[1].push_tile(&unshadowed, planes, channels as usize, spec.precision);
            // Direct light only darkens (D ≥ 0; the max only guards rounding); bounced light
            // off the object may brighten (D < 0).
            let floor = if bounces.bounces == 0 {
                0.0
            } else {
                f32::NEG_INFINITY
            };
            for (d, s) in shadow.iter_mut().zip(&unshadowed) {
                *d = (s - *d).max(floor);
            }
            if bounces.bounces > 0 {
                drop_faint_planes(&mut shadow, &unshadowed, planes);
            }
            sets[2].push_tile(&shadow, planes, channels as usize, spec.precision);
        }
        BlockResult {
            pixels,
            object_albedo,
            influence_albedo,
            sets,
            rays,
        }
    }

    /// Pixel `index` at `(x, y)`: its class, its transport with and without the object and its
    /// albedo (`None` where the camera sees nothing or the object changes nothing), and the rays
    /// traced for it either way.
    #[allow(clippy::type_complexity)]
    fn pixel(
        &self,
        index: u32,
        x: u32,
        y: u32,
    ) -> (Option<(PixelClass, Vec<f32>, Vec<f32>, [f32; 3])>, u64) {
        let (camera, scene, dome, spec) = (self.camera, self.scene, self.dome, self.spec);
        let (traced, masks, bounces) = (self.traced, &self.masks, self.bounces);
        let (ground, coarse_ground, coarse_bounce) =
            (&self.ground, &self.coarse_ground, self.coarse_bounce);
        let origin = self.origin;
        let centre = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
        let Some(dir) = camera.ray(centre) else {
            return (None, 0);
        };
        let Some(hit) = scene.intersect(origin, dir, true) else {
            return (None, 0);
        };
        let t = point_transport(
            scene,
            traced,
            ground,
            &hit,
            (spec.strata, spec.penumbra_strata),
            spec.seed,
            u64::from(index),
            masks.as_ref().map(|m| m.0.as_slice()),
        );
        let own = masks.as_ref().map(|(_, coarse, strata)| {
            point_transport(
                scene,
                dome,
                coarse_ground,
                &hit,
                (*strata, spec.penumbra_strata.map(|p| p.max(*strata + 1))),
                spec.seed ^ COARSE_SEED,
                u64::from(index),
                Some(coarse),
            )
        });
        let t = match self.nested {
            Some(nd) => with_coarse_sums(nd, t, own),
            None => t,
        };
        let mut rays = t.rays;
        let on_object = matches!(hit.kind, SurfaceKind::Object(_));
        let (class, with_object, without_object) = if bounces.bounces == 0 {
            let class = match () {
                _ if on_object => PixelClass::Object,
                _ if t.influenced => PixelClass::Influence,
                _ => return (None, rays),
            };
            (class, t.with_object, t.without_object)
        } else {
            if !on_object
                && !t.influenced
                && bounce::object_reflection_bound(scene, &hit) < MIN_BOUNCE_CHANGE
            {
                return (None, rays);
            }
            // On a nested dome the bounces are estimated over the coarse cells
            // (`with_bounce_sources`); `change` is the object's change to the point's
            // light as that transport measures it.
            let coarse = coarse_bounce.then(|| coarse_part(&t, dome.len()));
            let (bounce_dome, bounce_ground) = if coarse_bounce {
                (dome, coarse_ground.as_slice())
            } else {
                (traced, ground.as_slice())
            };
            let b = bounced_transport(
                scene,
                bounce_dome,
                bounce_ground,
                &hit,
                coarse.as_ref().unwrap_or(&t),
                bounces,
                spec.seed,
                u64::from(index),
                !on_object,
            );
            let change = bounce::relative_change(&b);
            let b = if coarse_bounce {
                with_bounce_sources(&t, &b)
            } else {
                b
            };
            rays += b.rays;
            let class = match () {
                _ if on_object => PixelClass::Object,
                _ if t.influenced || change >= MIN_BOUNCE_CHANGE => PixelClass::Influence,
                _ => return (None, rays),
            };
            (class, b.with_object, b.without_object)
        };
        (
            Some((class, with_object, without_object, hit.albedo.to_array())),
            rays,
        )
    }
}

/// Bake `scene` seen by `camera` under every cell of `dome`. `progress` is called with the number of
/// image blocks (see [`blocks`]) finished so far, from any thread.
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
    bake_shard(camera, scene, dome, spec, None, progress)
}

/// [`bake`] of one shard's image blocks only ([`Shard::owns`]; `None`: all of them): a part for
/// [`crate::bundle::merge`]. A part may hold no object pixel (the merge checks the whole);
/// `progress` counts the shard's own blocks.
///
/// # Errors
/// As [`bake`].
pub fn bake_shard(
    camera: &Camera,
    scene: &Scene,
    dome: &Dome,
    spec: &BakeSpec,
    shard: Option<Shard>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<BakedFrames, BakeError> {
    let _span = tracing::info_span!("bake", cells = dome.len(), shard = ?shard).entered();
    check_spec(scene, dome, spec)?;
    let nested = nested_dome(dome, spec)?;
    let start = Instant::now();
    let (w, h) = camera.size();
    let ctx = BakeContext::new(camera, scene, dome, spec, nested.as_ref());
    let done = AtomicU64::new(0);
    let [bw, bh] = spec.tile;
    // Blocks in parallel; each block's pixels in row order, classified, then encoded right away.
    let results: Vec<BlockResult> = blocks(w, h, spec.tile)
        .into_par_iter()
        .filter(|&(bx, by)| shard.is_none_or(|s| s.owns(bx / bw.max(1), by / bh.max(1))))
        .map(|(bx, by)| {
            let r = ctx.block(bx, by);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            r
        })
        .collect();
    let (n, channels) = (ctx.sources, ctx.channels);
    let mut out = BakedFrames {
        width: w,
        height: h,
        cells: n,
        channels,
        class_map: vec![PixelClass::Outside as u8; (w * h) as usize],
        object_albedo: Vec::new(),
        influence_albedo: Vec::new(),
        sets: Default::default(),
        rays: 0,
        seconds: 0.0,
        bounce_basis: None,
        refined: nested
            .as_ref()
            .filter(|nd| nd.refined_count() < nd.coarse().len())
            .map(|nd| {
                (0..nd.coarse().len() as u32)
                    .filter(|&c| nd.is_refined(c))
                    .collect()
            }),
        shard,
    };
    for r in results {
        for (index, class) in r.pixels {
            out.class_map[index as usize] = class as u8;
        }
        out.object_albedo.extend(r.object_albedo);
        out.influence_albedo.extend(r.influence_albedo);
        for (set, part) in out.sets.iter_mut().zip(r.sets) {
            set.append(part);
        }
        out.rays += r.rays;
    }
    if out.object_albedo.is_empty() && shard.is_none() {
        return Err(BakeError::ObjectNotVisible {
            width: w,
            height: h,
            position: camera.position.to_array(),
        });
    }
    // The bounce basis needs every block's frames: a part keeps one source per coarse cell and the
    // merge makes the basis (`crate::bundle::merge`).
    if ctx.coarse_bounce && shard.is_none() && spec.bounce_basis > 0.0 {
        out.bounce_basis = Some(crate::bundle::compress_bounce(
            &mut out,
            (spec.tile[0], spec.tile[1]),
            n - dome.len(),
            dome.len(),
            f64::from(spec.bounce_basis),
            spec.precision,
        ));
    }
    out.seconds = start.elapsed().as_secs_f64();
    tracing::info!(
        object = out.object_pixels(),
        influence = out.influence_pixels(),
        rays = out.rays,
        seconds = out.seconds,
        "bake done"
    );
    Ok(out)
}
