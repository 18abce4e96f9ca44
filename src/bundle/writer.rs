//! Writing a bundle: quantize, tile, checksum, and replace the target atomically.

use super::header::{HEADER_BYTES, Header};
use super::region::Region;
use super::{BakeRecord, BakedFrames};
use super::{BundleError, Meta};
use crate::dome::Dome;
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

struct CrcWriter<W: Write> {
    inner: W,
    crc: crc32fast::Hasher,
    written: u64,
}

impl<W: Write> CrcWriter<W> {
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.crc.update(bytes);
        self.written += bytes.len() as u64;
        self.inner.write_all(bytes)
    }

    fn pad_to(&mut self, offset: usize) -> std::io::Result<()> {
        let here = HEADER_BYTES as u64 + self.written;
        let zeros = vec![0u8; (offset as u64).saturating_sub(here) as usize];
        self.put(&zeros)
    }
}

/// Write the baked frames to `path` (through a temporary file renamed into place, so a failed write
/// never leaves a half bundle under the final name). Returns the file's size in bytes.
///
/// # Errors
/// [`BundleError::Io`] naming the file.
pub fn write_bundle(
    path: &Path,
    frames: &BakedFrames,
    dome: &Dome,
    bake: &impl BakeRecord,
    camera: serde_json::Value,
    scene_hash: u64,
) -> Result<u64, BundleError> {
    let _span = tracing::info_span!("write_bundle", path = %path.display()).entered();
    let io = |source| BundleError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = Meta {
        dome: dome.spec(),
        rings: dome.partition().rings().iter().map(|r| r.count).collect(),
        bake: serde_json::to_value(bake).map_err(|e| BundleError::Inconsistent {
            path: path.to_path_buf(),
            why: format!("bake settings: {e}"),
        })?,
        rays: frames.rays,
        writer: format!("relight {}", env!("CARGO_PKG_VERSION")),
        camera,
        nested: bake.fine_split().map(|split| super::NestedMeta {
            split,
            refined: frames.refined.clone(),
            bounce: frames.channels == 3,
            basis: frames.bounce_basis.clone(),
        }),
        channels: frames.channels,
        shard: frames.shard,
    };
    let meta_json = serde_json::to_vec(&meta).map_err(|e| io(std::io::Error::other(e)))?;
    let (w, h) = (frames.width, frames.height);
    let region = Region::from_class_map(&frames.class_map, w, h, (bake.tile()[0], bake.tile()[1]));
    // The header counts planes per tile: sources × channels.
    let cells = frames.cells * frames.channels as usize;
    let sets = &frames.sets;
    let mut albedo =
        Vec::with_capacity(12 * (frames.object_albedo.len() + frames.influence_albedo.len()));
    for a in frames.object_albedo.iter().chain(&frames.influence_albedo) {
        for v in a {
            albedo.extend_from_slice(&v.to_le_bytes());
        }
    }
    let mut header = Header {
        width: w,
        height: h,
        cells: cells as u32,
        precision: bake.precision(),
        block_width: bake.tile()[0],
        block_height: bake.tile()[1],
        object_pixels: frames.object_albedo.len() as u32,
        influence_pixels: frames.influence_albedo.len() as u32,
        scene_hash,
        meta_len: meta_json.len() as u64,
        stored_values: [sets[0].values, sets[1].values, sets[2].values],
        payload_len: 0,
        payload_crc: 0,
        bake_seconds: frames.seconds,
    };
    let layout = header.layout(region.object.tiles.len(), region.influence.tiles.len());
    let tmp = path.with_extension(format!("partial-{}", std::process::id()));
    let file = std::fs::File::create(&tmp).map_err(io)?;
    let mut w = CrcWriter {
        inner: std::io::BufWriter::with_capacity(1 << 20, file),
        crc: crc32fast::Hasher::new(),
        written: 0,
    };
    let result = (|| -> std::io::Result<()> {
        w.inner.write_all(&[0u8; HEADER_BYTES])?;
        w.put(&meta_json)?;
        w.pad_to(layout.class_map.start)?;
        w.put(&frames.class_map)?;
        w.pad_to(layout.albedo.start)?;
        w.put(&albedo)?;
        w.pad_to(layout.planes.start)?;
        for set in sets {
            w.put(&set.table_bytes())?;
        }
        for (set, range) in sets.iter().zip(&layout.values) {
            w.pad_to(range.start)?;
            w.put(&set.data)?;
        }
        header.payload_len = w.written;
        header.payload_crc = w.crc.clone().finalize();
        let mut file = w.inner.into_inner().map_err(|e| e.into_error())?;
        file.seek(SeekFrom::Start(0))?;
        file.write_all(&header.to_bytes())?;
        file.sync_all()
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(HEADER_BYTES as u64 + header.payload_len)
}
