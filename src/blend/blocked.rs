//! A bundle's dense f16 planes laid out block by block, so that the blend reads memory in one
//! stream.
//!
//! The bundle stores each tile's planes one after another: plane `k`'s values `x_k[0 .. n]`, then
//! plane `k + 1`'s. The blend's kernel sums [`BLOCK`] pixels over all of a tile's planes with the
//! sums in registers ([`super::kernel`]), so in the file's order it reads 48 bytes from each of
//! tens to hundreds of planes a few kilobytes apart, one stream per plane. On the 2-core EPYC that
//! walk reached 5.3 GB/s on one core against 13–16 GB/s for a plain sum over the same bytes
//! (`cargo bench --bench scale -- --sizes 1920x1080`, `RAYON_NUM_THREADS=1`), while the same
//! kernel from cache sums at about three times that rate: the streams, not the arithmetic, were
//! the limit.
//!
//! Here each tile's distinct dense planes ("slots", in the order of their offsets in the file) are
//! copied as
//!
//! ```text
//! values[start + (b · slots + k) · BLOCK + v] = x_k[b · BLOCK + v]     (zero past the tile's end)
//! ```
//!
//! so block `b`'s values of every plane are one contiguous run, and the blocks follow one another:
//! the kernel's walk over a tile is a single forward stream. The sum is formed in the same order
//! as [`super::kernel::Kernel::add_f16`]'s AVX2 kernel (each block from zero over the planes in
//! the gather's order, one fused multiply-add per value, then added to the output), so the two
//! give the same bits (`tests/blend.rs`).
//!
//! The copy holds the dense planes' bytes once more (the file's pages are released once it is made,
//! [`Bundle::release_values`]); it is made only for f16 bundles without a nested dome (a cut
//! blends a few hundred of a tile's thousands of planes, which the file's order serves as well),
//! only where the AVX2 kernel runs, and only when asked for ([`prepare`]): a run and the benches
//! ask, a single blend does not.

use super::kernel::{BLOCK, Kernel};
use crate::bundle::{Bundle, Plane, PlaneSet, Precision};
use half::f16;
use rayon::prelude::*;

/// No slot: the cell's plane in this tile is zero, constant or not f16.
pub const NO_SLOT: u32 = u32::MAX;

/// One plane set's tiles, blocked.
#[derive(Debug, Default)]
struct BlockedSet {
    /// Every tile's values, tile after tile.
    values: Vec<f16>,
    /// Per tile: its first value in `values` and its slot count.
    tiles: Vec<(usize, usize)>,
    /// Per tile and cell (`t · cells + cell`): the cell's slot, or [`NO_SLOT`].
    slot_of: Vec<u32>,
}

/// The dense f16 planes of a bundle, blocked for the blend (module docs).
#[derive(Debug, Default)]
pub struct BlockedPlanes {
    sets: [BlockedSet; 3],
    cells: usize,
}

/// One tile of a set, blocked: what the kernel reads.
#[derive(Debug, Clone, Copy)]
pub struct BlockedTile<'a> {
    /// The tile's values, `(b · slots + k) · BLOCK + v`.
    pub values: &'a [f16],
    /// Distinct dense planes in the tile.
    pub slots: usize,
    slot_of: &'a [u32],
}

impl BlockedTile<'_> {
    /// The slot of `cell`'s plane in this tile ([`NO_SLOT`] when it has none).
    pub fn slot(&self, cell: usize) -> u32 {
        self.slot_of[cell]
    }
}

/// `bundle`'s planes blocked, made at the first call and kept with the bundle
/// ([`Bundle::derived`]; the file's pages are then released, [`Bundle::release_values`]): none for
/// an f32 bundle, a nested one, or with `RELIGHT_BLOCKED=0` (for comparisons). The copy takes
/// one pass over the planes (1.6 s for the 942 MB 4K demo bundle), so it is made by what blends
/// a bundle many times — a run, the benches, through [`prepare`] — and not by a blend itself: a
/// photograph's one blend would pay more for the copy than it saves.
pub fn blocked_planes(bundle: &Bundle) -> Option<&BlockedPlanes> {
    bundle
        .derived(|| {
            let wanted = bundle.header().precision == Precision::F16
                && bundle.nested().is_none()
                && std::env::var("RELIGHT_BLOCKED").map_or(true, |v| v != "0");
            wanted.then(|| {
                let blocked = BlockedPlanes::new(bundle);
                bundle.release_values();
                blocked
            })
        })?
        .as_ref()
}

/// Make `bundle`'s blocked planes if this process's blend kernel reads them (the AVX2 one): what
/// a user that blends a bundle many times calls once first.
pub fn prepare(bundle: &Bundle) {
    if let Kernel::Avx2(_) = Kernel::get() {
        blocked_planes(bundle);
    }
}

/// The blocked planes of `bundle` if [`blocked_planes`] made them (what the blend reads).
pub fn made_blocked_planes(bundle: &Bundle) -> Option<&BlockedPlanes> {
    bundle.derived_if_made::<Option<BlockedPlanes>>()?.as_ref()
}

impl BlockedPlanes {
    /// Block every f16 plane of `bundle` (all three sets, in parallel over tiles).
    pub fn new(bundle: &Bundle) -> Self {
        let _span = tracing::info_span!("block_planes").entered();
        let cells = bundle.planes();
        let sets = [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow]
            .map(|set| block_set(bundle, set, cells));
        Self { sets, cells }
    }

    /// Tile `t` of `set`.
    ///
    /// # Panics
    /// If `t` is out of range.
    pub fn tile(&self, set: PlaneSet, t: usize) -> BlockedTile<'_> {
        let s = &self.sets[set as usize];
        let (start, slots) = s.tiles[t];
        let end = s.tiles.get(t + 1).map_or(s.values.len(), |n| n.0);
        BlockedTile {
            values: &s.values[start..end],
            slots,
            slot_of: &s.slot_of[t * self.cells..(t + 1) * self.cells],
        }
    }

    /// Bytes held (the blocked values and the slot tables).
    pub fn bytes(&self) -> usize {
        self.sets
            .iter()
            .map(|s| 2 * s.values.len() + 4 * s.slot_of.len() + 16 * s.tiles.len())
            .sum()
    }
}

/// The distinct f16 planes of tile `t` (by their first value's address, ascending) and each
/// nonzero cell's slot among them.
fn tile_slots(bundle: &Bundle, set: PlaneSet, t: usize) -> (Vec<&[f16]>, Vec<(u32, u32)>) {
    let mut planes: Vec<&[f16]> = Vec::new();
    let mut cells = Vec::new();
    for &cell in bundle.nonzero_cells(set, t) {
        if let Plane::F16(v, _) = bundle.plane(set, t, cell as usize) {
            planes.push(v);
            cells.push((cell, v.as_ptr() as usize));
        }
    }
    planes.sort_by_key(|p| p.as_ptr() as usize);
    planes.dedup_by_key(|p| p.as_ptr() as usize);
    let slots = cells
        .into_iter()
        .map(|(cell, at)| {
            let k = planes
                .binary_search_by_key(&at, |p| p.as_ptr() as usize)
                .expect("every plane has a slot");
            (cell, k as u32)
        })
        .collect();
    (planes, slots)
}

fn block_set(bundle: &Bundle, set: PlaneSet, cells: usize) -> BlockedSet {
    let tiles = &bundle.set_layout(set).tiles;
    let found: Vec<_> = (0..tiles.len())
        .into_par_iter()
        .map(|t| tile_slots(bundle, set, t))
        .collect();
    let mut layout = Vec::with_capacity(tiles.len());
    let mut slot_of = vec![NO_SLOT; tiles.len() * cells];
    let mut total = 0usize;
    for (t, (planes, slots)) in found.iter().enumerate() {
        layout.push((total, planes.len()));
        total += tiles[t].len().div_ceil(BLOCK) * BLOCK * planes.len();
        for &(cell, k) in slots {
            slot_of[t * cells + cell as usize] = k;
        }
    }
    let mut values = vec![f16::ZERO; total];
    let mut jobs = Vec::with_capacity(tiles.len());
    let mut rest: &mut [f16] = &mut values;
    for (t, (planes, _)) in found.iter().enumerate() {
        let n = tiles[t].len().div_ceil(BLOCK) * BLOCK * planes.len();
        let (head, tail) = rest.split_at_mut(n);
        jobs.push((head, planes));
        rest = tail;
    }
    jobs.into_par_iter().for_each(|(out, planes)| {
        let slots = planes.len();
        for (k, p) in planes.iter().enumerate() {
            for (b, chunk) in p.chunks(BLOCK).enumerate() {
                let at = (b * slots + k) * BLOCK;
                out[at..at + chunk.len()].copy_from_slice(chunk);
            }
        }
    });
    BlockedSet {
        values,
        tiles: layout,
        slot_of,
    }
}
