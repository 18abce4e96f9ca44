//! The reference-frame bundle: the on-disk form of the baked frames (see `docs/bundle.md`).
//!
//! A bundle is a 128-byte header, JSON metadata, the class map (the region), the albedo plane of the
//! O set, per-(tile, cell) scales, and the transport planes. Planes are tiled and source-major inside a
//! tile — all of cell 0's values for the tile's pixels, then cell 1's, … — so a blend streams each
//! kept cell's values for one tile in one contiguous read and accumulates into a cache-sized tile.
//! The file is memory-mapped and checked on open (sizes, checksums), so a damaged file is an error
//! and never an out-of-bounds read.

mod basis;
mod encode;
mod format;
mod header;
mod reader;
mod region;
mod shard;
mod stats;
mod writer;

pub use basis::{MAX_BASIS_CELLS, compress_bounce};
pub use encode::{EncodedSet, F16_TARGET, PlaneEntry, PlaneKind, Precision};
pub use format::{BakeRecord, BakedFrames, BounceBasis, MAX_SHARDS, PixelClass, Shard};

pub use header::{
    ALIGN, BAKE_SECONDS_AT, HEADER_BYTES, HEADER_CRC_END, Header, Layout, MAGIC, PLANE_ENTRY_BYTES,
    VERSION,
};
pub use reader::{Bundle, Plane, PlaneRef, PlaneSet, rgb_plane_weights};
pub use region::{Region, SetLayout};
pub use shard::merge;
pub use stats::describe;
pub use writer::write_bundle;

use crate::dome::DomeSpec;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[cfg(target_endian = "big")]
compile_error!(
    "relight bundles are little-endian and read in place; big-endian hosts are not supported"
);

/// The JSON metadata stored in a bundle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// The dome the frames were baked for.
    pub dome: DomeSpec,
    /// Cells per ring, zenith first: a check that the reader rebuilds the same dome.
    pub rings: Vec<u32>,
    /// The bake settings, as the bake wrote them (`relight::bake::BakeSpec` for relight's bake).
    pub bake: serde_json::Value,
    /// Shadow rays traced.
    pub rays: u64,
    /// The program that wrote it.
    pub writer: String,
    /// The pipeline file's camera, as given (for reference).
    pub camera: serde_json::Value,
    /// With a fine level: each coarse cell of `dome` split `split × split`. Sources are then the
    /// coarse cells (frames that are exact sums of their children) followed by the fine cells
    /// (and, with [`NestedMeta::bounce`], one source of bounced light per coarse cell).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nested: Option<NestedMeta>,
    /// Planes per source: 1 for scalar transport (`O_i = ρ·T_i`, grey light transport: direct light
    /// only), 3 for RGB transport (`[bake] bounces`: light bounced off coloured surfaces has a
    /// colour of its own). Plane `p` of a tile belongs to source `p / channels`, channel
    /// `p % channels`.
    #[serde(default = "Meta::one", skip_serializing_if = "Meta::is_one")]
    pub channels: u32,
    /// A part of a sharded bake (`relight bake --shard k/N`): its region holds only its own
    /// blocks' pixels; [`merge`] joins the parts into the whole bundle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

impl Meta {
    fn one() -> u32 {
        1
    }
    fn is_one(c: &u32) -> bool {
        *c == 1
    }
}

/// The fine level of a nested bundle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NestedMeta {
    /// Children per side of a coarse cell.
    pub split: u32,
    /// The coarse cells that keep their fine level (`[bake] fine_where`); absent: all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refined: Option<Vec<u32>>,
    /// Interreflection on a nested dome (`[bake] bounces` with `fine_split`, RGB transport): the
    /// coarse and fine frames hold direct light only (the three planes of a source alike), and
    /// after the fine cells come one source per coarse cell holding the light of that cell that
    /// reaches a pixel after bouncing off the scene. Bounced light varies slowly with the light's
    /// direction (it has passed through a diffuse reflection), so the coarse cell carries it at
    /// its children's mean radiance ([`crate::light::bounce_weights`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub bounce: bool,
    /// The bounce sources replaced by a low-rank basis of theirs (`[bake] bounce_basis`): the
    /// bundle stores `rank` basis frames after the fine cells, not one frame per coarse cell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basis: Option<BounceBasis>,
}

/// Errors reading or writing a bundle. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// The file cannot be read or written.
    #[error("bundle {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not a bundle.
    #[error(
        "{path} is not a relight bundle: it starts with {found:?}, expected {:?}",
        MAGIC
    )]
    BadMagic {
        /// The file.
        path: PathBuf,
        /// Its first bytes.
        found: Vec<u8>,
    },
    /// A format version this build does not read.
    #[error(
        "bundle {path} has format version {found}; this relight reads version {supported} (re-bake it)"
    )]
    Version {
        /// The file.
        path: PathBuf,
        /// The file's version.
        found: u32,
        /// What this build reads.
        supported: u32,
    },
    /// The header's checksum does not match.
    #[error(
        "bundle {path}: header checksum is {actual:#010x}, expected {expected:#010x} (the file is damaged)"
    )]
    HeaderChecksum {
        /// The file.
        path: PathBuf,
        /// Stored.
        expected: u32,
        /// Computed.
        actual: u32,
    },
    /// The payload's checksum does not match.
    #[error(
        "bundle {path}: payload checksum is {actual:#010x}, expected {expected:#010x} (the file is damaged)"
    )]
    PayloadChecksum {
        /// The file.
        path: PathBuf,
        /// Stored.
        expected: u32,
        /// Computed.
        actual: u32,
    },
    /// The file is shorter (or longer) than its header says.
    #[error(
        "bundle {path} is {actual} bytes, its header describes {expected} (truncated or damaged)"
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Size from the header.
        expected: u64,
        /// Size on disk.
        actual: u64,
    },
    /// Fields that contradict each other.
    #[error("bundle {path}: {why}")]
    Inconsistent {
        /// The file.
        path: PathBuf,
        /// What does not add up.
        why: String,
    },
}
