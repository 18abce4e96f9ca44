//! The blend and the gain map in one pass: each row of blocks' levels are computed right after
//! its sums are, while they are in cache, instead of being read back from memory by
//! [`Compositor::gain_map`] after the whole blend.
//!
//! What is saved is the gain map's read of the two influence sums (24 bytes a pixel: 48 MB at
//! 1080p, 190 MB at 4K) and its own pass's start-up; the sums are still written (the exposure
//! reference and the GPU's read-back use them), and the result is bit for bit the three steps
//! it replaces — [`blend_into`](crate::blend::tiled::blend_into), the addends'
//! [`BlendSums::add_sources`] in order, [`Compositor::gain_map`] — which
//! `tests/composite.rs` holds it to.

use super::gain::{RowLevels, row_levels};
use super::{CompositeError, CompositePlan, Compositor, GainMap};
use crate::blend::{Addends, BlendSums, tiled::blend_rows_into};
use crate::bundle::Bundle;
use glam::Vec3;

impl Compositor {
    /// `sums` = the blend of `bundle`'s kept cells with weights `r`, then each of `addends` in
    /// order (a sun's disks, a room's near patches), and `map` = its gain map, in one pass over
    /// the influence set (module docs). `sums.object_radiance` (a harmonic-image object) is
    /// read, not written: set it before. Returns the bytes of plane data read.
    ///
    /// # Errors
    /// [`CompositeError::WrongBlend`] when `plan` or `sums.object_radiance` is not of this
    /// bundle (nothing is blended then).
    ///
    /// # Panics
    /// As [`blend_into`](crate::blend::tiled::blend_into), and if an addend's planes are not of
    /// this bundle's sets.
    #[allow(clippy::too_many_arguments)]
    pub fn blend_gain_map(
        &self,
        plan: &CompositePlan,
        bundle: &Bundle,
        r: &[Vec3],
        kept: &[u32],
        addends: &[Addends<'_>],
        sums: &mut BlendSums,
        map: &mut GainMap,
    ) -> Result<u64, CompositeError> {
        let _span = tracing::debug_span!("blend_gain_map", kept = kept.len()).entered();
        let region = bundle.region();
        let (no, ni) = (region.object.len(), region.influence.len());
        // The plan and the object's radiance checked before anything is blended.
        if plan.object_order.len() != no
            || plan.influence_order.len() != ni
            || !(sums.object_radiance.is_empty() || sums.object_radiance.len() == no)
        {
            return Err(CompositeError::WrongBlend {
                got: plan.object_order.len(),
                got_influence: plan.influence_order.len(),
                expected: no,
                expected_influence: ni,
            });
        }
        for a in addends {
            a.check(0, no);
            a.check(1, ni);
            a.check(2, ni);
        }
        let rows: Vec<(std::ops::Range<usize>, RowLevels<'_>)> = plan
            .influence_row_tiles
            .iter()
            .cloned()
            .zip(row_levels(plan, map))
            .collect();
        let bytes = blend_rows_into(bundle, r, kept, sums, rows, |row, storage, d, s| {
            debug_assert_eq!(storage, row.storage);
            for a in addends {
                a.add_to(1, storage.start, s);
                a.add_to(2, storage.start, d);
            }
            self.levels(plan, row, d, s);
        });
        for a in addends {
            crate::blend::add_to_set(a, 0, &mut sums.object);
        }
        self.object_bytes(plan, bundle, sums, map);
        map.index_runs(plan);
        Ok(bytes)
    }
}
