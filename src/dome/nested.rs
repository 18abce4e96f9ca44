//! Nested domes: a coarse level whose every cell is split into `k × k` equal-area fine cells.
//!
//! The fine level is [`RingPartition::subdivide`] of the coarse one, so a direction's fine cell lies
//! inside its coarse cell by construction: `parent(fine.cell_of(d)) == coarse.cell_of(d)` for every
//! direction. Each level is a [`Dome`] with its own single `cell_of`, so the coarse level is a valid
//! flat dome for everything that exists (sampler, bake, blend), and the fine level too.

use super::{Dome, DomeError, DomeSpec};

/// Two levels of cells, fine inside coarse.
#[derive(Debug, Clone)]
pub struct NestedDome {
    coarse: Dome,
    fine: Dome,
    split: u32,
    parent: Vec<u32>,
    children: Vec<Vec<u32>>,
    refined: Vec<bool>,
}

impl NestedDome {
    /// Split every cell of the `coarse` dome into `split × split` children (e.g. 400 × 4² = 6400).
    ///
    /// # Errors
    /// [`DomeError`] when the coarse dome cannot be built, or the fine level would have more than
    /// [`crate::bounds::MAX_DOME_CELLS`] cells (checked before anything is built).
    pub fn new(coarse: DomeSpec, split: u32) -> Result<Self, DomeError> {
        let split = split.max(1);
        let fine = u64::from(coarse.cells) * u64::from(split) * u64::from(split);
        if fine > crate::bounds::MAX_DOME_CELLS {
            return Err(DomeError::TooManyCells {
                what: "cells × fine_split²",
                cells: fine,
            });
        }
        let coarse = Dome::new(coarse)?;
        let (partition, parent) = coarse.partition().subdivide(split);
        let fine = Dome::from_partition(coarse.spec(), partition);
        let mut children = vec![Vec::new(); coarse.len()];
        for (f, &p) in parent.iter().enumerate() {
            children[p as usize].push(f as u32);
        }
        let refined = vec![true; coarse.len()];
        Ok(Self {
            coarse,
            fine,
            split,
            parent,
            children,
            refined,
        })
    }

    /// Keep the fine level only under the coarse cells marked in `refined` (one flag per coarse
    /// cell; see [`crate::bake::fine_where`]): the others' children have no frames of their own.
    ///
    /// # Panics
    /// If `refined` does not have one flag per coarse cell.
    pub fn with_refined(mut self, refined: Vec<bool>) -> Self {
        assert_eq!(refined.len(), self.coarse.len(), "one flag per coarse cell");
        self.refined = refined;
        self
    }

    /// Whether coarse cell `c` keeps its fine level (every cell does unless
    /// [`Self::with_refined`] said otherwise).
    ///
    /// # Panics
    /// If `c` is not a coarse cell.
    pub fn is_refined(&self, c: u32) -> bool {
        self.refined[c as usize]
    }

    /// Coarse cells that keep their fine level.
    pub fn refined_count(&self) -> usize {
        self.refined.iter().filter(|r| **r).count()
    }

    /// The coarse level.
    pub fn coarse(&self) -> &Dome {
        &self.coarse
    }

    /// The fine level.
    pub fn fine(&self) -> &Dome {
        &self.fine
    }

    /// Children per side of a coarse cell.
    pub fn split(&self) -> u32 {
        self.split
    }

    /// The coarse cell holding fine cell `f`.
    ///
    /// # Panics
    /// If `f` is not a fine cell.
    pub fn parent(&self, f: u32) -> u32 {
        self.parent[f as usize]
    }

    /// The fine cells of coarse cell `c` (`split²` of them).
    ///
    /// # Panics
    /// If `c` is not a coarse cell.
    pub fn children(&self, c: u32) -> &[u32] {
        &self.children[c as usize]
    }
}
