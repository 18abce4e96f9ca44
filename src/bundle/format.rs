//! The bundle's format types: what the bake hands the writer ([`BakedFrames`]), how values are
//! stored ([`Precision`](super::Precision), in `encode.rs`), what each pixel is ([`PixelClass`]), and what the bundle needs of the bake
//! settings it records ([`BakeRecord`]). They live here so that the bundle depends on nothing of the
//! bake: the bake produces this format, the bundle stores and reads it.

use super::{EncodedSet, Precision};
use serde::Serialize;

/// Class of a pixel in the region map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum PixelClass {
    /// Not influenced: the composite is the camera frame.
    Outside = 0,
    /// Real surface that the object changes (shadows).
    Influence = 1,
    /// The virtual object.
    Object = 2,
}

/// The baked frames, encoded tile by tile as the bundle stores them (see `docs/bundle.md`): the
/// bake never holds every cell's frame for every pixel at once.
#[derive(Debug, Clone, PartialEq)]
pub struct BakedFrames {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Number of sources (cells).
    pub cells: usize,
    /// Planes per source: 1 (scalar transport) or 3 (RGB transport, channel-minor:
    /// plane `3i + c` is source `i`'s channel `c`).
    pub channels: u32,
    /// Per pixel, a [`PixelClass`] as u8, row-major.
    pub class_map: Vec<u8>,
    /// Linear albedo of the object pixels, in storage order (tiles of the region).
    pub object_albedo: Vec<[f32; 3]>,
    /// Linear albedo of the influence pixels, in storage order.
    pub influence_albedo: Vec<[f32; 3]>,
    /// The three plane sets: object `T°`, influence `Tˢ`, influence `D = Tˢ − T°` (zero wherever
    /// the object changes nothing, which is most (pixel, cell) pairs; `≥ 0` for direct light,
    /// negative where light the object reflects brightens the floor).
    pub sets: [EncodedSet; 3],
    /// Shadow rays traced.
    pub rays: u64,
    /// Wall-clock seconds of the bake.
    pub seconds: f64,
    /// A nested bake with `fine_where`: the coarse cells that keep their fine level.
    pub refined: Option<Vec<u32>>,
    /// A part of a sharded bake: the shard its blocks are.
    pub shard: Option<super::Shard>,
    /// The bounce sources replaced by a low-rank basis ([`super::compress_bounce`]).
    pub bounce_basis: Option<super::BounceBasis>,
}

impl BakedFrames {
    /// Object pixels.
    pub fn object_pixels(&self) -> usize {
        self.object_albedo.len()
    }

    /// Influence pixels.
    pub fn influence_pixels(&self) -> usize {
        self.influence_albedo.len()
    }
}

/// What the writer needs of the settings a bundle was baked with; the settings themselves are
/// stored in the metadata as given (`Meta::bake`).
pub trait BakeRecord: Serialize {
    /// Storage precision.
    fn precision(&self) -> Precision;
    /// Width and height of a storage tile's image block, pixels.
    fn tile(&self) -> [u32; 2];
    /// The fine level's split, if there is one.
    fn fine_split(&self) -> Option<u32>;
}
