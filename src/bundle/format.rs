//! The bundle's format types: what the bake hands the writer ([`BakedFrames`]), how values are
//! stored ([`Precision`](super::Precision), in `encode.rs`), what each pixel is ([`PixelClass`]), and what the bundle needs of the bake
//! settings it records ([`BakeRecord`]). They live here so that the bundle depends on nothing of the
//! bake: the bake produces this format, the bundle stores and reads it.

use super::{EncodedSet, Precision};
use serde::{Deserialize, Serialize};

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
    pub shard: Option<Shard>,
    /// The bounce sources replaced by a low-rank basis ([`super::compress_bounce`]).
    pub bounce_basis: Option<BounceBasis>,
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

/// Largest shard count (far more than any cluster needs; keeps a typo from making a million
/// empty parts).
pub const MAX_SHARDS: u32 = 4096;

/// Shard `index` of `count` (`0 ≤ index < count`): the image blocks on its diagonals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, from 0 (Kubernetes' `JOB_COMPLETION_INDEX`; Slurm's
    /// `SLURM_ARRAY_TASK_ID` with `--array=0-(N-1)`).
    pub index: u32,
    /// Shards in all.
    pub count: u32,
}

impl Shard {
    /// Whether the image block in column `bx` and row `by` of blocks is this shard's: its
    /// diagonal, `(bx + by) mod N`, is the shard's index. (Plain `b mod N` in raster order gives
    /// a whole column to one shard whenever the row of blocks is a multiple of `N` long, and the
    /// object's columns cost the most; along diagonals any compact patch of `m × N` blocks gives
    /// each shard `m` of them.)
    pub fn owns(&self, bx: u32, by: u32) -> bool {
        (u64::from(bx) + u64::from(by)) % u64::from(self.count) == u64::from(self.index)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// `k/N`, e.g. `0/4` … `3/4`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("shard {s:?}: expected k/N with 0 ≤ k < N ≤ {MAX_SHARDS}, e.g. 0/4");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u32, u32) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// The basis a bundle's bounce sources were replaced by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BounceBasis {
    /// Basis frames stored (the bundle's bounce sources), `k`.
    pub rank: u32,
    /// `U_Pj` at `mix[j·n + P]`, `k × n` row-major: coarse cell `P`'s coordinate on basis frame
    /// `j` (orthonormal rows).
    pub mix: Vec<f32>,
    /// `√(Σ_{j>k} λ_j / Σ λ_j)` of the normalized Gram matrix: the relative error of the frames.
    pub residual: f32,
}

impl BounceBasis {
    /// The weights of the basis frames for coarse-cell weights `w` (one per coarse cell):
    /// `m_j = Σ_P U_Pj w_P`.
    ///
    /// # Panics
    /// If `w` does not have one weight per coarse cell.
    pub fn mix<T>(&self, w: &[T]) -> Vec<T>
    where
        T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
    {
        let k = self.rank as usize;
        assert_eq!(w.len() * k, self.mix.len(), "one weight per coarse cell");
        (0..k)
            .map(|j| {
                let row = &self.mix[j * w.len()..(j + 1) * w.len()];
                row.iter()
                    .zip(w)
                    .fold(T::default(), |acc, (&u, &x)| acc + x * u)
            })
            .collect()
    }
}
