//! Near light in a running pipeline (`[near]`): the room's patches beside the dome in every
//! lighting update.
//!
//! Once per run: the room's mesh is loaded ([`Room::load`]), the map from the probe's pixels to
//! its patches made ([`RadianceMap::new`]), and every patch's frames traced over the bundle's
//! region ([`NearFrames::render`]) or read from the cache beside the bundle (keyed by the bundle's
//! scene hash, the room's corners and the samples, which are all the frames depend on: any change
//! traces them again; the key is in the file's name, so two rooms in one scene keep one each).
//! Per update ([`NearLight::split`]): each patch's radiance from the probe frame, and the frame
//! without the map's pixels for the dome; the blend adds `Σ L_i T_i` of the patches to the
//! dome's sums ([`NearLight::add`]) and the composite is unchanged.

use super::{NearFrames, Patch, RadianceMap, Room};
use crate::blend::BlendSums;
use crate::bundle::Bundle;
use crate::calib::ProbeCalib;
use crate::scene::{Camera, Scene};
use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `[near]`: a room's near sources.
///
/// ```toml
/// [near]
/// room = "room-near.obj"            # the room's mesh (relative to the pipeline file)
/// probe-position = [0.35, 0.55, 0.8] # where the probe's lens stands, scene frame (m)
/// samples = 8                       # area samples per side of a patch per pixel
/// model = "map"                     # or "distant": the comparison
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct NearSpec {
    /// The room's mesh, an OBJ file (relative to the pipeline file).
    pub room: PathBuf,
    /// The probe's centre of projection in the scene frame (m).
    pub probe_position: [f64; 3],
    /// Samples per side of each patch per pixel of the patches' frames (`side²` rays). Default 8.
    #[serde(default = "NearSpec::default_samples")]
    pub samples: u32,
    /// How the run lights with the room's light.
    #[serde(default)]
    pub model: NearModel,
}

/// `[near] model`: how a run lights with the room's light.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NearModel {
    /// Through the radiance map: each patch's radiance from the probe, its own frames.
    #[default]
    Map,
    /// As if the room were at infinity: the whole probe frame on the dome's cells, as relight
    /// lights without `[near]` (the synthetic camera and probe still render the room). The
    /// comparison, in the same run's figures.
    Distant,
}

impl NearSpec {
    fn default_samples() -> u32 {
        8
    }

    /// Whether the numbers can be used.
    ///
    /// # Errors
    /// A message naming the key, the value and what was expected.
    pub fn check(&self) -> Result<(), String> {
        if !self.probe_position.iter().all(|v| v.is_finite()) {
            return Err(format!(
                "[near] probe-position = {:?}: expected three finite coordinates (m)",
                self.probe_position
            ));
        }
        if !(1..=32).contains(&self.samples) {
            return Err(format!(
                "[near] samples = {}: expected 1..=32 per side of a patch",
                self.samples
            ));
        }
        Ok(())
    }

    /// The probe's position.
    pub fn probe_at(&self) -> DVec3 {
        DVec3::from_array(self.probe_position)
    }
}

/// The near light of a run: the map and every patch's frames.
#[derive(Debug)]
pub struct NearLight {
    /// The probe's pixels → patches; `None` where the light comes from the shadows (no probe
    /// frame is split).
    pub map: Option<RadianceMap>,
    /// Per patch, its frames over the bundle's region.
    pub frames: Vec<NearFrames>,
    /// The patches that share one radiance (the room's objects, [`Room::groups`]): the light
    /// from shadows solves one unknown per group.
    pub groups: Vec<Vec<usize>>,
}

impl NearLight {
    /// Each patch's radiance from `linear` (a linear probe frame), and into `rest` the frame
    /// without the pixels that see a patch (the dome's light: windows, an open sky).
    ///
    /// # Panics
    /// Without a map (a near light made for the light from shadows, which splits no frame).
    pub fn split(&self, linear: &[f32], rest: &mut Vec<f32>) -> Vec<Vec3> {
        let map = self
            .map
            .as_ref()
            .expect("a probe's near light is made with its map");
        map.beyond_into(linear, rest);
        map.radiance(linear).iter().map(|l| l.as_vec3()).collect()
    }

    /// `sums += Σ_i L_i T_i` over the patches (`radiance` from [`NearLight::split`]).
    pub fn add(&self, radiance: &[Vec3], sums: &mut BlendSums) {
        let sources: Vec<(&NearFrames, Vec3)> =
            self.frames.iter().zip(radiance.iter().copied()).collect();
        NearFrames::add_all(&sources, sums);
    }

    /// Per patch, its group's radiance of `per_group` (one per [`NearLight::groups`]).
    pub fn per_patch(&self, per_group: &[Vec3]) -> Vec<Vec3> {
        let mut out = vec![Vec3::ZERO; self.frames.len()];
        for (g, l) in self.groups.iter().zip(per_group) {
            for &i in g {
                out[i] = *l;
            }
        }
        out
    }

    /// Bytes of the patches' frames (f32).
    pub fn bytes(&self) -> u64 {
        self.frames
            .iter()
            .map(|f| 4 * (f.object.len() + f.unshadowed.len() + f.shadow.len()) as u64)
            .sum()
    }
}

/// What tracing a room's frames for a bundle needs.
pub struct NearTrace<'a> {
    /// The camera.
    pub camera: &'a Camera,
    /// The scene model.
    pub scene: &'a Scene,
    /// The bundle whose region the frames cover.
    pub bundle: &'a Bundle,
    /// The bundle's scene hash (part of the cache's key).
    pub scene_hash: u64,
    /// Samples per side of a patch.
    pub samples: u32,
}

/// How [`near_light`] got the frames.
#[derive(Debug, Clone, PartialEq)]
pub enum FramesFrom {
    /// Read from this cache file ([`frames_file`]).
    Cache(PathBuf),
    /// Traced, in this many seconds (and written to the cache).
    Traced(f64),
}

/// The near light of `room`, its map from the probe `probe` (its calibration and position;
/// `None` for light from the shadows, which splits no probe frame), its frames from the cache
/// beside the bundle cached at `bundle_cache` ([`frames_file`]) when they were traced for the
/// same key, else traced (`progress` told the patches done) and written there (a cache that
/// cannot be written is only a warning's matter: the frames are returned).
pub fn near_light(
    room: &Room,
    probe: Option<(&ProbeCalib, DVec3)>,
    t: &NearTrace<'_>,
    bundle_cache: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> (NearLight, FramesFrom) {
    let map = probe.map(|(calib, at)| RadianceMap::new(room.patches.clone(), calib, at));
    let key = frames_key(&room.patches, t);
    let cache = &frames_file(bundle_cache, key);
    let groups = room.groups();
    if let Some(frames) = read_frames(cache, key, &room.patches, t.bundle) {
        return (
            NearLight {
                map,
                frames,
                groups,
            },
            FramesFrom::Cache(cache.clone()),
        );
    }
    let t0 = std::time::Instant::now();
    let frames: Vec<NearFrames> = room
        .patches
        .iter()
        .enumerate()
        .map(|(k, patch)| {
            let f = NearFrames::render(t.camera, t.scene, t.bundle, patch, t.samples, k as u64);
            progress(k as u64 + 1);
            f
        })
        .collect();
    let seconds = t0.elapsed().as_secs_f64();
    if let Err(e) = write_frames(cache, key, &frames) {
        tracing::warn!("near frames not cached at {}: {e}", cache.display());
    }
    (
        NearLight {
            map,
            frames,
            groups,
        },
        FramesFrom::Traced(seconds),
    )
}

/// Where frames of key `key` are cached beside the bundle cached at `bundle_cache`:
/// `<bundle's stem>.<key, 16 hex digits>.near`.
pub fn frames_file(bundle_cache: &Path, key: u64) -> PathBuf {
    bundle_cache.with_extension(format!("{key:016x}.near"))
}

/// The frames' cache key: FNV-1a of the format, the scene hash, the samples and every corner.
fn frames_key(patches: &[Patch], t: &NearTrace<'_>) -> u64 {
    use std::hash::Hasher;
    let mut h = fnv::FnvHasher::default();
    h.write(MAGIC);
    h.write_u64(t.scene_hash);
    h.write_u32(t.samples);
    for p in patches {
        for c in p.corners {
            for v in c.to_array() {
                h.write_u64(v.to_bits());
            }
        }
    }
    h.finish()
}

/// The cache file's first bytes.
const MAGIC: &[u8; 8] = b"RLNEAR01";

/// The frames as `MAGIC, key, patches (u64), then per patch its three sets' lengths (u64) and
/// values (f32)`, little-endian.
fn write_frames(path: &Path, key: u64, frames: &[NearFrames]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&key.to_le_bytes());
    out.extend_from_slice(&(frames.len() as u64).to_le_bytes());
    for f in frames {
        for set in [&f.object, &f.unshadowed, &f.shadow] {
            out.extend_from_slice(&(set.len() as u64).to_le_bytes());
            for v in set.iter() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    // Written whole then renamed: a run stopped half way leaves no truncated cache.
    let tmp = path.with_extension("near.part");
    std::fs::write(&tmp, out)?;
    std::fs::rename(&tmp, path)
}

/// The frames in `path` if it holds `key`'s, each set of the bundle's lengths; `None` otherwise.
fn read_frames(
    path: &Path,
    key: u64,
    patches: &[Patch],
    bundle: &Bundle,
) -> Option<Vec<NearFrames>> {
    let bytes = std::fs::read(path).ok()?;
    let mut r = Reader {
        bytes: &bytes,
        at: 0,
    };
    if r.take(8)? != MAGIC || r.word()? != key || r.word()? != patches.len() as u64 {
        return None;
    }
    let region = bundle.region();
    let lengths = [
        region.object.len(),
        region.influence.len(),
        region.influence.len(),
    ];
    let mut frames = Vec::with_capacity(patches.len());
    for patch in patches {
        let mut sets: [Vec<f32>; 3] = Default::default();
        for (set, &len) in sets.iter_mut().zip(&lengths) {
            if r.word()? != len as u64 {
                return None;
            }
            *set = r
                .take(4 * len)?
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
        }
        let [object, unshadowed, shadow] = sets;
        frames.push(NearFrames {
            patch: *patch,
            object,
            unshadowed,
            shadow,
            rays: 0,
        });
    }
    (r.at == bytes.len()).then_some(frames)
}

/// A cursor over the cache file's bytes.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.bytes.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }

    fn word(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
}
