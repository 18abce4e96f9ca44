//! Writing a bundle: quantize, tile, checksum, and replace the target atomically.

use super::header::{HEADER_BYTES, Header};
use super::region::{Region, SetLayout};
use super::{BundleError, Meta};
use crate::bake::{BakeSpec, BakedFrames, Precision};
use crate::dome::Dome;
use half::f16;
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

/// In f16 bundles the largest value of each (tile, cell) is stored as this (2¹⁴, well below f16's
/// maximum of 65504); the smallest normal f16 (6.1e-5) then stands for 3.7e-9 of the tile's largest
/// value, so nothing that matters is subnormal.
pub const F16_TARGET: f32 = 16384.0;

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

/// How one (tile, cell) plane is stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlaneKind {
    /// Every value is zero: nothing stored, nothing blended.
    Zero,
    /// Every value is the same: only the value is stored, and the blend adds it once per tile.
    Constant,
    /// Values stored, times a scale.
    Dense,
}

impl PlaneKind {
    /// Code in the plane table.
    pub fn code(self) -> u32 {
        match self {
            PlaneKind::Zero => 0,
            PlaneKind::Constant => 1,
            PlaneKind::Dense => 2,
        }
    }
}

/// One plane-table entry: kind, scale (the constant for constant planes) and where dense values start
/// (in values, within the set's value section).
fn entry_bytes(kind: PlaneKind, scale: f32, offset: u64) -> [u8; 16] {
    let mut b = [0u8; 16];
    b[0..4].copy_from_slice(&kind.code().to_le_bytes());
    b[4..8].copy_from_slice(&scale.to_le_bytes());
    b[8..16].copy_from_slice(&offset.to_le_bytes());
    b
}

/// Encode one set: `values` pixel-major (`cells` per pixel, row-major pixel order), `row_index[p]` the
/// row-major position of pixel `p`, tiles from the region. Returns (plane table bytes, value bytes,
/// values stored).
fn encode_set(
    values: &[f32],
    cells: usize,
    set: &SetLayout,
    row_index: &[u32],
    precision: Precision,
) -> (Vec<u8>, Vec<u8>, u64) {
    let mut table = Vec::with_capacity(set.tiles.len() * cells * 16);
    let mut data = Vec::new();
    let mut stored = 0u64;
    let mut column = Vec::new();
    for tile in &set.tiles {
        for i in 0..cells {
            column.clear();
            column.extend(
                set.pixels[tile.clone()]
                    .iter()
                    .map(|&p| values[row_index[p as usize] as usize * cells + i]),
            );
            let first = column[0];
            if column.iter().all(|v| v.to_bits() == first.to_bits()) {
                let kind = if first == 0.0 {
                    PlaneKind::Zero
                } else {
                    PlaneKind::Constant
                };
                table.extend_from_slice(&entry_bytes(
                    kind,
                    if first == 0.0 { 0.0 } else { first },
                    0,
                ));
                continue;
            }
            let scale = match precision {
                Precision::F32 => 1.0,
                Precision::F16 => column.iter().fold(0.0f32, |m, v| m.max(v.abs())) / F16_TARGET,
            };
            table.extend_from_slice(&entry_bytes(PlaneKind::Dense, scale, stored));
            stored += column.len() as u64;
            match precision {
                Precision::F32 => column
                    .iter()
                    .for_each(|v| data.extend_from_slice(&v.to_le_bytes())),
                Precision::F16 => {
                    let inv = 1.0 / scale;
                    column.iter().for_each(|v| {
                        data.extend_from_slice(&f16::from_f32(v * inv).to_le_bytes())
                    });
                }
            }
        }
    }
    (table, data, stored)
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
    bake: &BakeSpec,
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
        bake: bake.clone(),
        rays: frames.rays,
        writer: format!("relight {}", env!("CARGO_PKG_VERSION")),
        camera,
    };
    let meta_json = serde_json::to_vec(&meta).map_err(|e| io(std::io::Error::other(e)))?;
    let (w, h) = (frames.width, frames.height);
    let region = Region::from_class_map(&frames.class_map, w, h, (bake.tile[0], bake.tile[1]));
    let mut row_index = vec![0u32; (w * h) as usize];
    for set in [&frames.object_pixels, &frames.influence_pixels] {
        for (k, &p) in set.iter().enumerate() {
            row_index[p as usize] = k as u32;
        }
    }
    let cells = frames.cells;
    let sets = [
        encode_set(
            &frames.object_t,
            cells,
            &region.object,
            &row_index,
            bake.precision,
        ),
        encode_set(
            &frames.influence_s,
            cells,
            &region.influence,
            &row_index,
            bake.precision,
        ),
        encode_set(
            &frames.influence_d,
            cells,
            &region.influence,
            &row_index,
            bake.precision,
        ),
    ];
    let mut albedo = Vec::new();
    for (set, source) in [
        (&region.object, &frames.object_albedo),
        (&region.influence, &frames.influence_albedo),
    ] {
        for &p in &set.pixels {
            for v in source[row_index[p as usize] as usize] {
                albedo.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let mut header = Header {
        width: w,
        height: h,
        cells: cells as u32,
        precision: bake.precision,
        block_width: bake.tile[0],
        block_height: bake.tile[1],
        object_pixels: frames.object_pixels.len() as u32,
        influence_pixels: frames.influence_pixels.len() as u32,
        scene_hash,
        meta_len: meta_json.len() as u64,
        stored_values: [sets[0].2, sets[1].2, sets[2].2],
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
        for (table, _, _) in &sets {
            w.put(table)?;
        }
        for ((_, data, _), range) in sets.iter().zip(&layout.values) {
            w.pad_to(range.start)?;
            w.put(data)?;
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
