//! The region a bundle stores, and the order of its pixels.
//!
//! The class map says which pixels are object pixels and which are influence pixels. Each set is
//! cut into tiles: one tile per `block_width × block_height` block of the image that holds at least one
//! of the set's pixels, blocks in row order, pixels row-major inside a block. Square-ish blocks keep
//! a cell's shadow footprint in few tiles, so most (tile, cell) planes of the object's effect are zero.
//! Writer and reader both derive the order from the class map here, so they cannot disagree.

use super::PixelClass;
use std::ops::Range;

/// Pixels of one set in storage order, and the tiles that split them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SetLayout {
    /// Pixel indices (`y·width + x`), in storage order.
    pub pixels: Vec<u32>,
    /// Ranges of `pixels`, one per tile.
    pub tiles: Vec<Range<usize>>,
}

impl SetLayout {
    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }
}

/// Both sets of a region.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Object pixels.
    pub object: SetLayout,
    /// Influence pixels.
    pub influence: SetLayout,
}

impl Region {
    /// Order the pixels of `class_map` (`width × height`, row-major) into blocks.
    pub fn from_class_map(class_map: &[u8], width: u32, height: u32, block: (u32, u32)) -> Self {
        let (bw, bh) = (block.0.max(1), block.1.max(1));
        let mut object = SetLayout::default();
        let mut influence = SetLayout::default();
        for by in (0..height).step_by(bh as usize) {
            for bx in (0..width).step_by(bw as usize) {
                let (o0, i0) = (object.pixels.len(), influence.pixels.len());
                for y in by..(by + bh).min(height) {
                    for x in bx..(bx + bw).min(width) {
                        let p = y * width + x;
                        match class_map[p as usize] {
                            c if c == PixelClass::Object as u8 => object.pixels.push(p),
                            c if c == PixelClass::Influence as u8 => influence.pixels.push(p),
                            _ => {}
                        }
                    }
                }
                if object.pixels.len() > o0 {
                    object.tiles.push(o0..object.pixels.len());
                }
                if influence.pixels.len() > i0 {
                    influence.tiles.push(i0..influence.pixels.len());
                }
            }
        }
        Self { object, influence }
    }
}
