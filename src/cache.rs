//! Baking a pipeline into a bundle, and the bundle cache: `Pipeline::cache_path()`
//! (`out/bundles/<scene hash>.bundle`), reused while the scene hash in its header matches, baked
//! otherwise. The binary, the tests and the benches all get their bundles here.

use crate::bake::{BakeError, BakedFrames, bake_shard};
use crate::bundle::Shard;
use crate::bundle::{Bundle, BundleError, describe, write_bundle};
use crate::config::Pipeline;
use std::path::{Path, PathBuf};

/// Errors baking or caching a bundle.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// The bake failed.
    #[error("baking {path}: {source}")]
    Bake {
        /// The pipeline file.
        path: PathBuf,
        /// Why.
        source: BakeError,
    },
    /// The bundle could not be written or read back.
    #[error(transparent)]
    Bundle(#[from] BundleError),
    /// A directory or the `.inspect.json` beside the bundle could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Bake `p` into `output` (its directory created); `progress` is told the tiles done. Returns the
/// frames (for their statistics) and the file's size.
///
/// # Errors
/// [`CacheError`] naming the pipeline file or the bundle.
pub fn bake_to(
    p: &Pipeline,
    output: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(BakedFrames, u64), CacheError> {
    bake_shard_to(p, output, None, progress)
}

/// [`bake_to`] of one shard (`None`: the whole bake), written as a part for
/// [`crate::bundle::merge`].
///
/// # Errors
/// As [`bake_to`].
pub fn bake_shard_to(
    p: &Pipeline,
    output: &Path,
    shard: Option<Shard>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(BakedFrames, u64), CacheError> {
    check_glossy(p)?;
    // A harmonic-image object's own pixels come from its harmonics: the bundle carries its shadows,
    // which no glossy lobe changes (direct light), so its glossy parts are baked by their albedo.
    let diffuse;
    let scene = if p.scene.is_glossy() {
        diffuse = p.scene.without_specular();
        &diffuse
    } else {
        &p.scene
    };
    let frames =
        bake_shard(&p.camera, scene, &p.dome, &p.file.bake, shard, progress).map_err(|source| {
            CacheError::Bake {
                path: p.path.clone(),
                source,
            }
        })?;
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| CacheError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let camera = serde_json::to_value(&p.file.camera).unwrap_or_default();
    let bytes = write_bundle(
        output,
        &frames,
        &p.dome,
        &p.file.bake,
        camera,
        p.scene_hash(),
    )?;
    Ok((frames, bytes))
}

/// A pipeline whose object has glossy parts needs `[object] harmonics`: a bundle holds diffuse
/// transport only ([`BakeError::Glossy`]). Checked before the cache is looked at, so that a
/// bundle baked for the harmonic-image object's shadows is not shown as the object itself.
fn check_glossy(p: &Pipeline) -> Result<(), CacheError> {
    match p.scene.glossy_part() {
        Some(part) if p.file.object.harmonics.is_none() => Err(CacheError::Bake {
            path: p.path.clone(),
            source: BakeError::Glossy { part: part.into() },
        }),
        _ => Ok(()),
    }
}

/// How [`cached`] got its bundle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cached {
    /// The file was there, baked from this scene.
    Hit,
    /// It was baked now.
    Baked {
        /// Sources baked.
        cells: usize,
        /// Seconds the bake took.
        seconds: f64,
        /// Size of the file.
        bytes: u64,
    },
}

/// The bundle at `path` if it was baked from this scene (same scene hash), else bake it there and
/// write its description beside it (`<name>.inspect.json`).
///
/// # Errors
/// [`CacheError`] naming the pipeline file or the bundle.
pub fn cached(
    p: &Pipeline,
    path: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(Bundle, Cached), CacheError> {
    check_glossy(p)?;
    if let Some(b) = Bundle::open(path)
        .ok()
        .filter(|b| b.header().scene_hash == p.scene_hash())
    {
        return Ok((b, Cached::Hit));
    }
    let (frames, bytes) = bake_to(p, path, progress)?;
    let b = Bundle::open(path)?;
    let inspect = path.with_extension("inspect.json");
    let text = serde_json::to_string_pretty(&describe(&b)).unwrap_or_default();
    std::fs::write(&inspect, text).map_err(|source| CacheError::Io {
        path: inspect,
        source,
    })?;
    Ok((
        b,
        Cached::Baked {
            cells: frames.cells,
            seconds: frames.seconds,
            bytes,
        },
    ))
}
