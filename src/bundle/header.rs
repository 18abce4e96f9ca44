//! The bundle's fixed 128-byte header and the layout of the sections that follow it.
//! The format is described for users in `docs/bundle.md`; this file is its implementation.

use super::BundleError;
use super::Precision;
use std::path::Path;

/// First eight bytes of every bundle.
pub const MAGIC: [u8; 8] = *b"RLBUNDLE";
/// The format version this build reads and writes.
pub const VERSION: u32 = 1;
/// Size of the fixed header, bytes.
pub const HEADER_BYTES: usize = 128;
/// Every section starts at a multiple of this (a cache line), so planes can be read in place.
pub const ALIGN: usize = 64;
/// Bytes `[0, HEADER_CRC_END)` are covered by the header checksum (stored right after them).
pub const HEADER_CRC_END: usize = 100;
/// Offset of `bake_seconds`, the one field outside every checksum (a timing, not content).
pub const BAKE_SECONDS_AT: usize = 104;
/// Bytes per entry of the plane table.
pub const PLANE_ENTRY_BYTES: usize = 16;
/// Largest image the format accepts (pixels): the program-wide [`crate::bounds::MAX_PIXELS`].
pub const MAX_PIXELS: u64 = crate::bounds::MAX_PIXELS;
/// Most planes per tile (the header's `cells`: sources × channels) the format accepts: a coarse
/// and a fine level of at most [`crate::bounds::MAX_CELLS`] cells each and a bounce source per
/// coarse cell, three planes (RGB transport) each.
pub const MAX_PLANES: u32 = 3 * 3 * crate::bounds::MAX_CELLS as u32;

/// The fixed header.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Number of cells (sources).
    pub cells: u32,
    /// Storage precision.
    pub precision: Precision,
    /// Width of a tile's image block, pixels.
    pub block_width: u32,
    /// Height of a tile's image block, pixels.
    pub block_height: u32,
    /// Object pixels.
    pub object_pixels: u32,
    /// Influence pixels.
    pub influence_pixels: u32,
    /// Hash of the scene and camera the bundle was baked for.
    pub scene_hash: u64,
    /// Length of the JSON metadata, bytes.
    pub meta_len: u64,
    /// Values stored densely for each plane set: object `T°`, influence `Tˢ`, influence `D`.
    pub stored_values: [u64; 3],
    /// Bytes after the header.
    pub payload_len: u64,
    /// CRC-32 of the payload.
    pub payload_crc: u32,
    /// Seconds the bake took (informational, not checksummed).
    pub bake_seconds: f64,
}

/// The header's 128 bytes as they lie in the file (little-endian, which the bundle module requires
/// of its host): read and written whole through `bytemuck`, no field picked out by hand. The
/// header checksum covers bytes `0..100` ([`HEADER_CRC_END`]); `bake_seconds` lies after it.
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct RawHeader {
    magic: [u8; 8],
    version: u32,
    header_bytes: u32,
    width: u32,
    height: u32,
    cells: u32,
    precision: u32,
    block_width: u32,
    block_height: u32,
    object_pixels: u32,
    influence_pixels: u32,
    scene_hash: u64,
    meta_len: u64,
    stored_values: [u64; 3],
    payload_len: u64,
    payload_crc: u32,
    header_crc: u32,
    bake_seconds: f64,
    reserved: [u8; 16],
}

const _: () = assert!(std::mem::size_of::<RawHeader>() == HEADER_BYTES);
const _: () = assert!(std::mem::offset_of!(RawHeader, header_crc) == HEADER_CRC_END);
const _: () = assert!(std::mem::offset_of!(RawHeader, bake_seconds) == BAKE_SECONDS_AT);

/// Byte ranges of the sections. The first two follow from the header; the rest also need the number
/// of tiles of each set, which follows from the class map.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// JSON metadata.
    pub meta: std::ops::Range<usize>,
    /// Class map, one byte per pixel.
    pub class_map: std::ops::Range<usize>,
    /// Albedo of object pixels then influence pixels (storage order), 3 × f32 each.
    pub albedo: std::ops::Range<usize>,
    /// Plane table: for each set (object `T°`, influence `Tˢ`, influence `D`), tile-major then
    /// cell-major, one 16-byte entry per (tile, cell).
    pub planes: std::ops::Range<usize>,
    /// Dense values of each set.
    pub values: [std::ops::Range<usize>; 3],
}

fn align(x: usize) -> usize {
    x.div_ceil(ALIGN) * ALIGN
}

impl Precision {
    /// Bytes per stored value.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F16 => 2,
            Precision::F32 => 4,
        }
    }

    fn code(self) -> u32 {
        match self {
            Precision::F16 => 1,
            Precision::F32 => 2,
        }
    }
}

impl Header {
    /// Byte range of the class map (it follows the metadata).
    pub fn class_map_range(&self) -> std::ops::Range<usize> {
        let start = align(HEADER_BYTES + self.meta_len as usize);
        start..start + (self.width as usize) * (self.height as usize)
    }

    /// Where each section lives, given the number of tiles of the object and influence sets. Sizes
    /// cannot overflow: [`Header::parse`] bounds every count.
    pub fn layout(&self, object_tiles: usize, influence_tiles: usize) -> Layout {
        let cells = self.cells as usize;
        let meta = HEADER_BYTES..HEADER_BYTES + self.meta_len as usize;
        let next = |prev: &std::ops::Range<usize>, len: usize| {
            let start = align(prev.end);
            start..start + len
        };
        let class_map = self.class_map_range();
        let pixels = self.object_pixels as usize + self.influence_pixels as usize;
        let albedo = next(&class_map, pixels * 12);
        let entries = (object_tiles + 2 * influence_tiles) * cells;
        let planes = next(&albedo, entries * PLANE_ENTRY_BYTES);
        let b = self.precision.bytes();
        let v0 = next(&planes, self.stored_values[0] as usize * b);
        let v1 = next(&v0, self.stored_values[1] as usize * b);
        let v2 = next(&v1, self.stored_values[2] as usize * b);
        Layout {
            meta,
            class_map,
            albedo,
            planes,
            values: [v0, v1, v2],
        }
    }

    /// The header's 128 bytes.
    pub fn to_bytes(&self) -> [u8; HEADER_BYTES] {
        let mut raw = RawHeader {
            magic: MAGIC,
            version: VERSION,
            header_bytes: HEADER_BYTES as u32,
            width: self.width,
            height: self.height,
            cells: self.cells,
            precision: self.precision.code(),
            block_width: self.block_width,
            block_height: self.block_height,
            object_pixels: self.object_pixels,
            influence_pixels: self.influence_pixels,
            scene_hash: self.scene_hash,
            meta_len: self.meta_len,
            stored_values: self.stored_values,
            payload_len: self.payload_len,
            payload_crc: self.payload_crc,
            header_crc: 0,
            bake_seconds: self.bake_seconds,
            reserved: [0; 16],
        };
        raw.header_crc = crc32fast::hash(&bytemuck::bytes_of(&raw)[..HEADER_CRC_END]);
        let mut b = [0u8; HEADER_BYTES];
        b.copy_from_slice(bytemuck::bytes_of(&raw));
        b
    }

    /// Parse and check the header of a file of `file_len` bytes.
    ///
    /// # Errors
    /// [`BundleError`] for a short file, wrong magic or version, a corrupt header, or sizes that do
    /// not add up to the file's length.
    pub fn parse(b: &[u8], file_len: u64, path: &Path) -> Result<Self, BundleError> {
        let p = || path.to_path_buf();
        if b.len() >= MAGIC.len() && b[..MAGIC.len()] != MAGIC {
            return Err(BundleError::BadMagic {
                path: p(),
                found: b[..MAGIC.len()].to_vec(),
            });
        }
        if b.len() < HEADER_BYTES {
            return Err(BundleError::Truncated {
                path: p(),
                expected: HEADER_BYTES as u64,
                actual: b.len() as u64,
            });
        }
        let raw: RawHeader = bytemuck::pod_read_unaligned(&b[..HEADER_BYTES]);
        if raw.version != VERSION {
            return Err(BundleError::Version {
                path: p(),
                found: raw.version,
                supported: VERSION,
            });
        }
        let crc = crc32fast::hash(&b[..HEADER_CRC_END]);
        if crc != raw.header_crc {
            return Err(BundleError::HeaderChecksum {
                path: p(),
                expected: raw.header_crc,
                actual: crc,
            });
        }
        let bad = |why: String| BundleError::Inconsistent { path: p(), why };
        if raw.header_bytes as usize != HEADER_BYTES {
            return Err(bad(format!(
                "header size {}, expected {HEADER_BYTES}",
                raw.header_bytes
            )));
        }
        let precision = match raw.precision {
            1 => Precision::F16,
            2 => Precision::F32,
            other => {
                return Err(bad(format!(
                    "precision code {other}, expected 1 (f16) or 2 (f32)"
                )));
            }
        };
        let h = Header {
            width: raw.width,
            height: raw.height,
            cells: raw.cells,
            precision,
            block_width: raw.block_width,
            block_height: raw.block_height,
            object_pixels: raw.object_pixels,
            influence_pixels: raw.influence_pixels,
            scene_hash: raw.scene_hash,
            meta_len: raw.meta_len,
            stored_values: raw.stored_values,
            payload_len: raw.payload_len,
            payload_crc: raw.payload_crc,
            bake_seconds: raw.bake_seconds,
        };
        let pixels = u64::from(h.width) * u64::from(h.height);
        if h.width == 0 || h.height == 0 || pixels > MAX_PIXELS {
            return Err(bad(format!(
                "image {}x{}, expected 1..={MAX_PIXELS} pixels",
                h.width, h.height
            )));
        }
        if h.cells == 0 || h.cells > MAX_PLANES {
            return Err(bad(format!(
                "{} planes per tile, expected 1..={MAX_PLANES}",
                h.cells
            )));
        }
        if h.block_width == 0 || h.block_height == 0 {
            return Err(bad(format!(
                "tile block {}x{}, expected positive sides",
                h.block_width, h.block_height
            )));
        }
        let region = u64::from(h.object_pixels) + u64::from(h.influence_pixels);
        if region > pixels {
            return Err(bad(format!(
                "{} object + {} influence pixels exceed the {pixels}-pixel image",
                h.object_pixels, h.influence_pixels
            )));
        }
        let limits = [
            u64::from(h.object_pixels),
            u64::from(h.influence_pixels),
            u64::from(h.influence_pixels),
        ];
        for (set, (&stored, &most)) in h.stored_values.iter().zip(&limits).enumerate() {
            if stored > most * u64::from(h.cells) {
                return Err(bad(format!(
                    "plane set {set} stores {stored} values, more than its {most} pixels x {} cells",
                    h.cells
                )));
            }
        }
        if h.meta_len > h.payload_len {
            return Err(bad(format!(
                "metadata of {} bytes, longer than the {}-byte payload",
                h.meta_len, h.payload_len
            )));
        }
        if h.payload_len != file_len.saturating_sub(HEADER_BYTES as u64) {
            return Err(BundleError::Truncated {
                path: p(),
                expected: HEADER_BYTES as u64 + h.payload_len,
                actual: file_len,
            });
        }
        if h.class_map_range().end as u64 > file_len {
            return Err(BundleError::Truncated {
                path: p(),
                expected: h.class_map_range().end as u64,
                actual: file_len,
            });
        }
        Ok(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            width: 160,
            height: 120,
            cells: 400,
            precision: Precision::F16,
            block_width: 64,
            block_height: 32,
            object_pixels: 3,
            influence_pixels: 5,
            scene_hash: 0x0123_4567_89ab_cdef,
            meta_len: 10,
            stored_values: [1, 2, 3],
            payload_len: 1000,
            payload_crc: 0xdead_beef,
            bake_seconds: 1.5,
        }
    }

    #[test]
    fn fields_sit_where_docs_bundle_md_says() {
        let b = header().to_bytes();
        assert_eq!(&b[..8], &MAGIC);
        let u32_at = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
        let u64_at = |at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
        assert_eq!(
            (u32_at(8), u32_at(12), u32_at(16), u32_at(20)),
            (VERSION, 128, 160, 120)
        );
        assert_eq!(
            (u32_at(24), u32_at(28), u32_at(32), u32_at(36)),
            (400, 1, 64, 32)
        );
        assert_eq!((u32_at(40), u32_at(44)), (3, 5));
        assert_eq!((u64_at(48), u64_at(56)), (0x0123_4567_89ab_cdef, 10));
        assert_eq!(
            (u64_at(64), u64_at(72), u64_at(80), u64_at(88)),
            (1, 2, 3, 1000)
        );
        assert_eq!(u32_at(96), 0xdead_beef);
        assert_eq!(u32_at(100), crc32fast::hash(&b[..100]));
        assert_eq!(f64::from_le_bytes(b[104..112].try_into().unwrap()), 1.5);
        assert!(b[112..].iter().all(|&x| x == 0));
    }
}
