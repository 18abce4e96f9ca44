//! Sharded bakes: shard `k` of `N` bakes every `N`-th image block from block `k`, written as a
//! *part* (a bundle of the whole frame whose region holds only its blocks' pixels, marked with
//! its shard in the metadata); [`merge`] joins the `N` parts into the bundle one process would
//! have written, byte for byte (the bake time aside: the one field outside every checksum, which
//! the merge sets to the parts' sum). Shard `k` owns the blocks on the diagonals
//! `(bx + by) mod N = k` ([`Shard::owns`]).
//!
//! Why blocks and not cells: each block's pixels are traced once for every cell, so a cell shard
//! would repeat the camera rays and every bounce path in each shard (and the bounce estimator's
//! stopping rule reads all of a pixel's planes at once); blocks split the work with nothing done
//! twice. Interleaved rather than contiguous ranges, so that the object's blocks, which cost the
//! most, spread over every shard.

use super::{
    BakeRecord, BakedFrames, Bundle, BundleError, EncodedSet, Meta, PixelClass, PlaneEntry,
    PlaneKind, PlaneRef, PlaneSet, Precision, write_bundle,
};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The bake settings exactly as a part recorded them (so the merged bundle's metadata is the
/// one-process bake's, byte for byte).
#[derive(Debug, Serialize)]
#[serde(transparent)]
struct RecordedBake {
    value: serde_json::Value,
    #[serde(skip)]
    precision: Precision,
    #[serde(skip)]
    tile: [u32; 2],
    #[serde(skip)]
    fine_split: Option<u32>,
}

impl BakeRecord for RecordedBake {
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

/// Join the parts at `paths` (in any order) into `output`; returns the merged frames' bundle
/// size in bytes.
///
/// # Errors
/// [`BundleError`] naming the file at fault: a part that does not open, one that is not a part,
/// parts of different bakes (size, cells, settings, scene), a shard missing or given twice, or a
/// merged region without an object pixel.
pub fn merge(paths: &[PathBuf], output: &Path) -> Result<u64, BundleError> {
    let _span = tracing::info_span!("merge", parts = paths.len()).entered();
    let inconsistent = |path: &Path, why: String| BundleError::Inconsistent {
        path: path.to_path_buf(),
        why,
    };
    let first = paths
        .first()
        .ok_or_else(|| inconsistent(output, "no parts to merge".into()))?;
    let mut parts: Vec<Option<Bundle>> = Vec::new();
    let mut reference: Option<(Meta, u64)> = None;
    for path in paths {
        let b = Bundle::open(path)?;
        let shard = b.meta().shard.ok_or_else(|| {
            inconsistent(
                path,
                "is a whole bundle, not a part of a sharded bake (relight bake --shard k/N)".into(),
            )
        })?;
        // Every part must be of one bake: its metadata (but the shard and its rays) and its
        // header's fixed fields equal the first part's.
        let mut meta = b.meta().clone();
        meta.shard = None;
        meta.rays = 0;
        let h = b.header();
        let key = (h.width, h.height, h.cells, h.block_width, h.block_height);
        match &reference {
            None => {
                parts.resize_with(shard.count as usize, || None);
                reference = Some((meta, h.scene_hash));
            }
            Some((m, hash)) => {
                let f = parts.iter().flatten().next().expect("a part").header();
                let want = (f.width, f.height, f.cells, f.block_width, f.block_height);
                if key != want || *hash != h.scene_hash || *m != meta {
                    return Err(inconsistent(
                        path,
                        format!(
                            "is a part of another bake than {} (size, cells, blocks, scene or \
                             settings differ)",
                            first.display()
                        ),
                    ));
                }
            }
        }
        if shard.count as usize != parts.len() {
            return Err(inconsistent(
                path,
                format!(
                    "is shard {shard}, but {} is one of {}",
                    first.display(),
                    parts.len()
                ),
            ));
        }
        let slot = &mut parts[shard.index as usize];
        if slot.is_some() {
            return Err(inconsistent(path, format!("shard {shard} is given twice")));
        }
        *slot = Some(b);
    }
    let missing: Vec<String> = parts
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_none())
        .map(|(k, _)| format!("{k}/{}", parts.len()))
        .collect();
    if !missing.is_empty() {
        return Err(inconsistent(
            output,
            format!("missing shards {}", missing.join(", ")),
        ));
    }
    let parts: Vec<Bundle> = parts.into_iter().flatten().collect();
    let mut frames = join(&parts);
    if frames.object_albedo.is_empty() {
        return Err(inconsistent(
            output,
            "the merged region has no object pixel (the camera does not see the object)".into(),
        ));
    }
    let p0 = &parts[0];
    let (meta, h) = (p0.meta(), p0.header());
    let record = RecordedBake {
        value: meta.bake.clone(),
        precision: h.precision,
        tile: [h.block_width, h.block_height],
        fine_split: meta.nested.as_ref().map(|n| n.split),
    };
    // The parts keep one bounce source per coarse cell; the basis needs every block's frames, so
    // the merge makes it, as one process does after its last block.
    let basis = meta
        .bake
        .get("bounce_basis")
        .and_then(serde_json::Value::as_f64);
    if let (Some(e), Some(range)) = (basis.filter(|e| *e > 0.0), p0.bounce_sources()) {
        frames.bounce_basis = Some(super::compress_bounce(
            &mut frames,
            (h.block_width, h.block_height),
            range.start,
            range.len(),
            e,
            h.precision,
        ));
    }
    write_bundle(
        output,
        &frames,
        p0.dome(),
        &record,
        meta.camera.clone(),
        h.scene_hash,
    )
}

/// The frames of `parts` (shard `k` at index `k`) in block order, as one bake appends them.
fn join(parts: &[Bundle]) -> BakedFrames {
    let p0 = &parts[0];
    let h = p0.header();
    let (w, ht) = (h.width, h.height);
    let (bw, bh) = (h.block_width.max(1), h.block_height.max(1));
    let blocks_x = w.div_ceil(bw) as usize;
    let n = parts.len();
    let channels = p0.channels() as u32;
    let planes = h.cells as usize;
    let mut out = BakedFrames {
        width: w,
        height: ht,
        cells: planes / channels as usize,
        channels,
        class_map: vec![PixelClass::Outside as u8; (w * ht) as usize],
        object_albedo: Vec::new(),
        influence_albedo: Vec::new(),
        sets: Default::default(),
        rays: parts.iter().map(|p| p.meta().rays).sum(),
        seconds: parts.iter().map(|p| p.header().bake_seconds).sum(),
        refined: p0.meta().nested.as_ref().and_then(|m| m.refined.clone()),
        shard: None,
        bounce_basis: None,
    };
    for p in parts {
        for (o, &c) in out.class_map.iter_mut().zip(p.class_map()) {
            if c != PixelClass::Outside as u8 {
                *o = c;
            }
        }
    }
    // Per part, the next tile of each set; a tile belongs to the block of its first pixel.
    let block_of = |pixel: u32| {
        let (x, y) = (pixel % w, pixel / w);
        (y / bh) as usize * blocks_x + (x / bw) as usize
    };
    let mut next = vec![[0usize; 2]; n];
    let blocks = blocks_x * ht.div_ceil(bh) as usize;
    for b in 0..blocks {
        let (bx, by) = ((b % blocks_x) as u32, (b / blocks_x) as u32);
        let k = parts
            .iter()
            .position(|p| p.meta().shard.is_some_and(|s| s.owns(bx, by)))
            .expect("every block has its shard");
        let part = &parts[k];
        for (s, influence) in [(0usize, false), (1, true)] {
            let layout = part.set_layout(if influence {
                PlaneSet::Unshadowed
            } else {
                PlaneSet::Object
            });
            let t = next[k][s];
            let Some(tile) = layout.tiles.get(t) else {
                continue;
            };
            if block_of(layout.pixels[tile.start]) != b {
                continue;
            }
            next[k][s] += 1;
            let albedo = (tile.start..tile.end).map(|i| part.albedo(influence, i));
            if influence {
                out.influence_albedo.extend(albedo);
                for (set, into) in [(PlaneSet::Unshadowed, 1), (PlaneSet::Shadow, 2)] {
                    out.sets[into].append(tile_set(part, set, t, tile.len(), planes));
                }
            } else {
                out.object_albedo.extend(albedo);
                out.sets[0].append(tile_set(part, PlaneSet::Object, t, tile.len(), planes));
            }
        }
    }
    out
}

/// Tile `t` of `set` in `part` as the bake encoded it: its plane entries, dense offsets from 0,
/// and its dense values (one contiguous run: the bake writes a tile's dense planes in order; a
/// plane sharing its source's previous plane's values points into that run).
fn tile_set(part: &Bundle, set: PlaneSet, t: usize, pixels: usize, planes: usize) -> EncodedSet {
    let mut entries = Vec::with_capacity(planes);
    let mut first: Option<u64> = None;
    let mut end = 0u64;
    for cell in 0..planes {
        entries.push(match part.plane_ref(set, t, cell) {
            PlaneRef::Zero => PlaneEntry {
                kind: PlaneKind::Zero,
                scale: 0.0,
                offset: 0,
            },
            PlaneRef::Constant(v) => PlaneEntry {
                kind: PlaneKind::Constant,
                scale: v,
                offset: 0,
            },
            PlaneRef::Dense { offset, scale } => {
                let offset = offset as u64;
                let base = *first.get_or_insert(offset);
                end = end.max(offset + pixels as u64);
                PlaneEntry {
                    kind: PlaneKind::Dense,
                    scale,
                    offset: offset - base,
                }
            }
        });
    }
    let bytes = part.header().precision.bytes();
    let start = first.unwrap_or(0) as usize * bytes;
    let dense = first.map_or(0, |base| end - base);
    EncodedSet {
        entries,
        data: part.values(set)[start..start + dense as usize * bytes].to_vec(),
        values: dense,
    }
}
