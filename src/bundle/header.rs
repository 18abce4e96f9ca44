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
/// Most sources the format accepts: a coarse and a fine level of at most
/// [`crate::bounds::MAX_CELLS`] cells each.
pub const MAX_CELLS: u32 = 2 * crate::bounds::MAX_CELLS as u32;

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
        let mut b = [0u8; HEADER_BYTES];
        b[0..8].copy_from_slice(&MAGIC);
        let u32s = [
            (8, VERSION),
            (12, HEADER_BYTES as u32),
            (16, self.width),
            (20, self.height),
            (24, self.cells),
            (28, self.precision.code()),
            (32, self.block_width),
            (36, self.block_height),
            (40, self.object_pixels),
            (44, self.influence_pixels),
            (96, self.payload_crc),
        ];
        for (at, v) in u32s {
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        let u64s = [
            (48, self.scene_hash),
            (56, self.meta_len),
            (64, self.stored_values[0]),
            (72, self.stored_values[1]),
            (80, self.stored_values[2]),
            (88, self.payload_len),
        ];
        for (at, v) in u64s {
            b[at..at + 8].copy_from_slice(&v.to_le_bytes());
        }
        let crc = crc32fast::hash(&b[..HEADER_CRC_END]);
        b[HEADER_CRC_END..HEADER_CRC_END + 4].copy_from_slice(&crc.to_le_bytes());
        b[BAKE_SECONDS_AT..BAKE_SECONDS_AT + 8].copy_from_slice(&self.bake_seconds.to_le_bytes());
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
        let u32_at = |at: usize| u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
        let u64_at = |at: usize| {
            let mut x = [0u8; 8];
            x.copy_from_slice(&b[at..at + 8]);
            u64::from_le_bytes(x)
        };
        let stored_crc_payload = |b: &[u8]| u32::from_le_bytes([b[96], b[97], b[98], b[99]]);
        let version = u32_at(8);
        if version != VERSION {
            return Err(BundleError::Version {
                path: p(),
                found: version,
                supported: VERSION,
            });
        }
        let stored_crc = u32_at(HEADER_CRC_END);
        let crc = crc32fast::hash(&b[..HEADER_CRC_END]);
        if crc != stored_crc {
            return Err(BundleError::HeaderChecksum {
                path: p(),
                expected: stored_crc,
                actual: crc,
            });
        }
        let bad = |why: String| BundleError::Inconsistent { path: p(), why };
        if u32_at(12) as usize != HEADER_BYTES {
            return Err(bad(format!(
                "header size {}, expected {HEADER_BYTES}",
                u32_at(12)
            )));
        }
        let precision = match u32_at(28) {
            1 => Precision::F16,
            2 => Precision::F32,
            other => {
                return Err(bad(format!(
                    "precision code {other}, expected 1 (f16) or 2 (f32)"
                )));
            }
        };
        let h = Header {
            width: u32_at(16),
            height: u32_at(20),
            cells: u32_at(24),
            precision,
            block_width: u32_at(32),
            block_height: u32_at(36),
            object_pixels: u32_at(40),
            influence_pixels: u32_at(44),
            scene_hash: u64_at(48),
            meta_len: u64_at(56),
            stored_values: [u64_at(64), u64_at(72), u64_at(80)],
            payload_len: u64_at(88),
            payload_crc: stored_crc_payload(b),
            bake_seconds: f64::from_le_bytes(
                b[BAKE_SECONDS_AT..BAKE_SECONDS_AT + 8]
                    .try_into()
                    .unwrap_or([0; 8]),
            ),
        };
        let pixels = u64::from(h.width) * u64::from(h.height);
        if h.width == 0 || h.height == 0 || pixels > MAX_PIXELS {
            return Err(bad(format!(
                "image {}x{}, expected 1..={MAX_PIXELS} pixels",
                h.width, h.height
            )));
        }
        if h.cells == 0 || h.cells > MAX_CELLS {
            return Err(bad(format!("{} cells, expected 1..={MAX_CELLS}", h.cells)));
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
