//! Writing a bundle: quantize, tile, checksum, and replace the target atomically.

use super::header::{HEADER_BYTES, Header};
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

/// Scale for one (tile, cell) of values.
fn scale_of(values: impl Iterator<Item = f32>, precision: Precision) -> f32 {
    match precision {
        Precision::F32 => 1.0,
        Precision::F16 => {
            let max = values.fold(0.0f32, |m, v| m.max(v.abs()));
            if max > 0.0 { max / F16_TARGET } else { 0.0 }
        }
    }
}

/// Write `planes` (pixel-major, `cells` values per pixel) tiled, returning the per-(tile, cell) scales
/// and the bytes.
fn tiled(planes: &[f32], cells: usize, tile: usize, precision: Precision) -> (Vec<f32>, Vec<u8>) {
    let pixels = planes.len() / cells.max(1);
    let mut scales = Vec::new();
    let mut bytes = Vec::with_capacity(pixels * cells * precision.bytes());
    for start in (0..pixels).step_by(tile.max(1)) {
        let end = (start + tile).min(pixels);
        for i in 0..cells {
            let column = (start..end).map(|k| planes[k * cells + i]);
            let scale = scale_of(column.clone(), precision);
            scales.push(scale);
            match precision {
                Precision::F32 => column.for_each(|v| bytes.extend_from_slice(&v.to_le_bytes())),
                Precision::F16 => {
                    let inv = if scale > 0.0 { 1.0 / scale } else { 0.0 };
                    column.for_each(|v| {
                        bytes.extend_from_slice(&f16::from_f32(v * inv).to_le_bytes());
                    });
                }
            }
        }
    }
    (scales, bytes)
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
    let tile = bake.tile_pixels as usize;
    let (o_scales, o_bytes) = tiled(&frames.o, frames.cells, tile, bake.precision);
    let (s_scales, s_bytes) = tiled(&frames.s, frames.cells, tile, bake.precision);
    let mut header = Header {
        width: frames.width,
        height: frames.height,
        cells: frames.cells as u32,
        precision: bake.precision,
        tile_pixels: bake.tile_pixels,
        object_pixels: frames.object_pixels as u32,
        influence_pixels: frames.influence_pixels() as u32,
        scene_hash,
        meta_len: meta_json.len() as u64,
        payload_len: 0,
        payload_crc: 0,
        bake_seconds: frames.seconds,
    };
    let layout = header.layout();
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
        let albedo: Vec<u8> = frames
            .albedo
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        w.put(&albedo)?;
        for (range, scales) in [(&layout.o_scales, &o_scales), (&layout.s_scales, &s_scales)] {
            w.pad_to(range.start)?;
            let bytes: Vec<u8> = scales.iter().flat_map(|v| v.to_le_bytes()).collect();
            w.put(&bytes)?;
        }
        w.pad_to(layout.o_planes.start)?;
        w.put(&o_bytes)?;
        w.pad_to(layout.s_planes.start)?;
        w.put(&s_bytes)?;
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
