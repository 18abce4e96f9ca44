//! The bundle's fixed 128-byte header and the layout of the sections that follow it.
//! The format is described for users in `docs/bundle.md`; this file is its implementation.

use super::BundleError;
use crate::bake::Precision;
use std::path::Path;

/// First eight bytes of every bundle.
pub const MAGIC: [u8; 8] = *b"RLBUNDLE";
/// The format version this build reads and writes.
pub const VERSION: u32 = 1;
/// Size of the fixed header, bytes.
pub const HEADER_BYTES: usize = 128;
/// Every section starts at a multiple of this (a cache line), so planes can be read in place.
pub const ALIGN: usize = 64;
/// Bytes `[0, HEADER_CRC_END)` are covered by the header checksum.
pub const HEADER_CRC_END: usize = 84;
/// Offset of `bake_seconds`, the one field outside every checksum (a timing, not content).
pub const BAKE_SECONDS_AT: usize = 88;
/// Largest image the format accepts (pixels), so sizes can never overflow.
pub const MAX_PIXELS: u64 = 1 << 28;
/// Largest dome the format accepts.
pub const MAX_CELLS: u32 = 1 << 20;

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
    /// Pixels per tile.
    pub tile_pixels: u32,
    /// Object pixels.
    pub object_pixels: u32,
    /// Influence pixels.
    pub influence_pixels: u32,
    /// Hash of the scene and camera the bundle was baked for.
    pub scene_hash: u64,
    /// Length of the JSON metadata, bytes.
    pub meta_len: u64,
    /// Bytes after the header.
    pub payload_len: u64,
    /// CRC-32 of the payload.
    pub payload_crc: u32,
    /// Seconds the bake took (informational, not checksummed).
    pub bake_seconds: f64,
}

/// Byte ranges of the sections, derived from the header alone.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// JSON metadata.
    pub meta: std::ops::Range<usize>,
    /// Class map, one byte per pixel.
    pub class_map: std::ops::Range<usize>,
    /// Albedo of O-set pixels, 3 × f32 each.
    pub albedo: std::ops::Range<usize>,
    /// Per (tile, cell) scales of the O planes, f32.
    pub o_scales: std::ops::Range<usize>,
    /// Per (tile, cell) scales of the S planes, f32.
    pub s_scales: std::ops::Range<usize>,
    /// O planes, tile-major then cell-major.
    pub o_planes: std::ops::Range<usize>,
    /// S planes.
    pub s_planes: std::ops::Range<usize>,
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
    /// Pixels in the O set.
    pub fn o_set(&self) -> usize {
        self.object_pixels as usize + self.influence_pixels as usize
    }

    /// Tiles covering `pixels` pixels.
    pub fn tiles(&self, pixels: usize) -> usize {
        pixels.div_ceil(self.tile_pixels as usize)
    }

    /// Where each section lives. Sizes cannot overflow: [`Header::parse`] bounds every count.
    pub fn layout(&self) -> Layout {
        let cells = self.cells as usize;
        let o = self.o_set();
        let s = self.influence_pixels as usize;
        let meta = HEADER_BYTES..HEADER_BYTES + self.meta_len as usize;
        let next = |prev: &std::ops::Range<usize>, len: usize| {
            let start = align(prev.end);
            start..start + len
        };
        let class_map = next(&meta, (self.width as usize) * (self.height as usize));
        let albedo = next(&class_map, o * 12);
        let o_scales = next(&albedo, self.tiles(o) * cells * 4);
        let s_scales = next(&o_scales, self.tiles(s) * cells * 4);
        let b = self.precision.bytes();
        let o_planes = next(&s_scales, o * cells * b);
        let s_planes = next(&o_planes, s * cells * b);
        Layout {
            meta,
            class_map,
            albedo,
            o_scales,
            s_scales,
            o_planes,
            s_planes,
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
            (32, self.tile_pixels),
            (36, self.object_pixels),
            (40, self.influence_pixels),
        ];
        for (at, v) in u32s {
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        b[48..56].copy_from_slice(&self.scene_hash.to_le_bytes());
        b[56..64].copy_from_slice(&(HEADER_BYTES as u64).to_le_bytes());
        b[64..72].copy_from_slice(&self.meta_len.to_le_bytes());
        b[72..80].copy_from_slice(&self.payload_len.to_le_bytes());
        b[80..84].copy_from_slice(&self.payload_crc.to_le_bytes());
        let crc = crc32fast::hash(&b[..HEADER_CRC_END]);
        b[84..88].copy_from_slice(&crc.to_le_bytes());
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
        if b.len() < HEADER_BYTES {
            return Err(BundleError::Truncated {
                path: p(),
                expected: HEADER_BYTES as u64,
                actual: b.len() as u64,
            });
        }
        if b[0..8] != MAGIC {
            return Err(BundleError::BadMagic {
                path: p(),
                found: b[0..8].to_vec(),
            });
        }
        let u32_at = |at: usize| u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
        let u64_at = |at: usize| {
            let mut x = [0u8; 8];
            x.copy_from_slice(&b[at..at + 8]);
            u64::from_le_bytes(x)
        };
        let version = u32_at(8);
        if version != VERSION {
            return Err(BundleError::Version {
                path: p(),
                found: version,
                supported: VERSION,
            });
        }
        let stored_crc = u32_at(84);
        let crc = crc32fast::hash(&b[..HEADER_CRC_END]);
        if crc != stored_crc {
            return Err(BundleError::HeaderChecksum {
                path: p(),
                expected: stored_crc,
                actual: crc,
            });
        }
        let bad = |why: String| BundleError::Inconsistent { path: p(), why };
        if u32_at(12) as usize != HEADER_BYTES || u64_at(56) != HEADER_BYTES as u64 {
            return Err(bad(format!(
                "header size {} / metadata offset {}, expected {HEADER_BYTES}",
                u32_at(12),
                u64_at(56)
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
            tile_pixels: u32_at(32),
            object_pixels: u32_at(36),
            influence_pixels: u32_at(40),
            scene_hash: u64_at(48),
            meta_len: u64_at(64),
            payload_len: u64_at(72),
            payload_crc: u32_at(80),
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
        if h.tile_pixels == 0 {
            return Err(bad("tile size 0".into()));
        }
        if u64::from(h.object_pixels) + u64::from(h.influence_pixels) > pixels {
            return Err(bad(format!(
                "{} object + {} influence pixels exceed the {pixels}-pixel image",
                h.object_pixels, h.influence_pixels
            )));
        }
        if h.meta_len > file_len {
            return Err(bad(format!(
                "metadata of {} bytes in a {file_len}-byte file",
                h.meta_len
            )));
        }
        let end = h.layout().s_planes.end as u64;
        if h.payload_len != file_len.saturating_sub(HEADER_BYTES as u64) || end != file_len {
            return Err(BundleError::Truncated {
                path: p(),
                expected: end,
                actual: file_len,
            });
        }
        Ok(h)
    }
}
