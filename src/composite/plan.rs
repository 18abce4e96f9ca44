//! The bundle's raster plan: runs of contiguous region pixels in raster order, in bands of rows,
//! built once per bundle; each gain map and each frame's apply walks it.

use crate::bundle::Bundle;

/// Rows per parallel band of [`Compositor::apply`](super::Compositor::apply): bands of a 640-pixel row are 30 KB, big enough
/// that a task's overhead (≈ 1 µs) is small against its copy.
pub const BAND_ROWS: usize = 16;

/// Identity pixels an active stretch of [`GainMap::index_active`] runs on across rather than
/// end: computing them costs about 0.1 ns a channel, a run's own overhead (a copy of the gap, a
/// call, a mispredicted loop exit) about 25 ns.
pub const BRIDGE_PIXELS: u32 = 32;

/// [`CompositePlan::pixel_slots`] of a pixel outside the region.
pub const SLOT_NONE: u32 = u32::MAX;

/// [`CompositePlan::pixel_slots`]: the flag of an object pixel.
pub const SLOT_OBJECT: u32 = 1 << 31;

/// A run of pixels of one class in one row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Run {
    /// First pixel (`y·width + x`).
    pub(super) start: u32,
    /// Pixels.
    pub(super) len: u32,
    /// Index of its first pixel among its class's pixels in raster order.
    pub(super) data: u32,
    /// Object (true) or influence pixels.
    pub(super) object: bool,
}

/// The raster layout of a bundle's region: its pixels as runs per row, and where each pixel sits
/// in the bundle's storage order. Built once per bundle.
#[derive(Debug, Clone)]
pub struct CompositePlan {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) runs: Vec<Run>,
    /// `band_runs[b]..band_runs[b + 1]` are the runs of band `b` ([`BAND_ROWS`] rows).
    pub(super) band_runs: Vec<u32>,
    /// `band_influence[b]..band_influence[b + 1]`: the influence pixels (raster order) of band `b`.
    pub(super) band_influence: Vec<u32>,
    /// Storage index of each object pixel, in raster order.
    pub(super) object_order: Vec<u32>,
    /// Storage index of each influence pixel, in raster order.
    pub(super) influence_order: Vec<u32>,
    /// Raster index (among influence pixels) of each influence pixel, in storage order.
    pub(super) influence_slot: Vec<u32>,
    /// The influence set's rows of blocks: a contiguous storage range (its tiles) and the
    /// contiguous raster range holding the same pixels; together they cover both orders.
    pub(super) influence_rows: Vec<(std::ops::Range<usize>, std::ops::Range<usize>)>,
}

impl CompositePlan {
    /// The plan of `bundle`'s region.
    pub fn new(bundle: &Bundle) -> Self {
        let h = bundle.header();
        let (w, ht) = (h.width, h.height);
        let region = bundle.region();
        // Class and storage index of every region pixel, in raster order.
        let n = w as usize * ht as usize;
        let mut slot = vec![u32::MAX; n];
        let mut is_object = vec![false; n];
        for (k, &p) in region.object.pixels.iter().enumerate() {
            slot[p as usize] = k as u32;
            is_object[p as usize] = true;
        }
        for (k, &p) in region.influence.pixels.iter().enumerate() {
            slot[p as usize] = k as u32;
        }
        let (mut object_order, mut influence_order) = (Vec::new(), Vec::new());
        let mut runs: Vec<Run> = Vec::new();
        let mut band_runs = vec![0u32];
        let mut band_influence = vec![0u32];
        for y in 0..ht as usize {
            for x in 0..w as usize {
                let p = y * w as usize + x;
                if slot[p] == u32::MAX {
                    continue;
                }
                let object = is_object[p];
                let order = if object {
                    &mut object_order
                } else {
                    &mut influence_order
                };
                let data = order.len() as u32;
                order.push(slot[p]);
                match runs.last_mut() {
                    Some(r)
                        if r.object == object
                            && (r.start + r.len) as usize == p
                            && (r.start as usize) / w as usize == y =>
                    {
                        r.len += 1
                    }
                    _ => runs.push(Run {
                        start: p as u32,
                        len: 1,
                        data,
                        object,
                    }),
                }
            }
            if (y + 1) % BAND_ROWS == 0 || y + 1 == ht as usize {
                band_runs.push(runs.len() as u32);
                band_influence.push(influence_order.len() as u32);
            }
        }
        let mut influence_slot = vec![0u32; influence_order.len()];
        for (i, &k) in influence_order.iter().enumerate() {
            influence_slot[k as usize] = i as u32;
        }
        // Tiles are blocks in row order: a row of blocks is a storage range, and (in raster
        // order) a range of the influence list.
        let row_pixels = w as usize * h.block_height.max(1) as usize;
        let pixels = &region.influence.pixels;
        let row_of = |k: usize| pixels[k] as usize / row_pixels;
        let first_at = |b: usize| {
            influence_order.partition_point(|&k| (pixels[k as usize] as usize) < b * row_pixels)
        };
        let tiles = &region.influence.tiles;
        let mut influence_rows = Vec::new();
        let mut t = 0;
        while t < tiles.len() {
            let (t0, b) = (t, row_of(tiles[t].start));
            while t < tiles.len() && row_of(tiles[t].start) == b {
                t += 1;
            }
            influence_rows.push((
                tiles[t0].start..tiles[t - 1].end,
                first_at(b)..first_at(b + 1),
            ));
        }
        Self {
            width: w,
            height: ht,
            runs,
            band_runs,
            band_influence,
            object_order,
            influence_order,
            influence_slot,
            influence_rows,
        }
    }

    /// Runs of contiguous pixels (a measure of how well the frame streams).
    pub fn runs(&self) -> usize {
        self.runs.len()
    }

    /// The frame size.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Storage index of each object pixel, in raster order.
    pub fn object_order(&self) -> &[u32] {
        &self.object_order
    }

    /// Storage index of each influence pixel, in raster order.
    pub fn influence_order(&self) -> &[u32] {
        &self.influence_order
    }

    /// Per pixel of the frame: [`SLOT_NONE`] outside the region, [`SLOT_OBJECT`] `|` its index in
    /// raster order for an object pixel, its index in raster order for an influence pixel.
    pub fn pixel_slots(&self) -> Vec<u32> {
        let mut slots = vec![SLOT_NONE; self.width as usize * self.height as usize];
        for r in &self.runs {
            for i in 0..r.len {
                slots[(r.start + i) as usize] = if r.object {
                    SLOT_OBJECT | (r.data + i)
                } else {
                    r.data + i
                };
            }
        }
        slots
    }
}
