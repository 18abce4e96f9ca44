//! The per-frame half of the composite: a camera frame and the current [`GainMap`] → the output
//! frame, in place or into a buffer, over the plan's runs in parallel bands.

use super::gain::GainMap;
use super::kernel::LookupKernel;
use super::plan::{BAND_ROWS, CompositePlan};
use super::table::ApplyTable;
use super::{CompositeError, Compositor};
use rayon::prelude::*;

impl Compositor {
    /// The camera-rate half: `camera` (RGB8 of `plan`'s size) with `map` into `out` (resized to
    /// the frame; no allocation once it has the capacity), bands of rows in parallel on rayon's
    /// pool.
    ///
    /// # Errors
    /// [`CompositeError::WrongSize`] for a frame of another size, [`CompositeError::WrongBlend`]
    /// for a map of another plan.
    pub fn apply(
        &self,
        plan: &CompositePlan,
        map: &GainMap,
        camera: &[u8],
        width: u32,
        height: u32,
        out: &mut Vec<u8>,
    ) -> Result<(), CompositeError> {
        self.apply_in(plan, map, camera, (width, height), out, true)
    }

    /// [`Compositor::apply`] on the calling thread alone: the pipeline's compositor, whose frames
    /// must not queue behind the lighting stage's blend in rayon's pool (the operating system
    /// shares the cores between the stages' threads instead, and a frame waits for no update).
    ///
    /// # Errors
    /// As [`Compositor::apply`].
    pub fn apply_serial(
        &self,
        plan: &CompositePlan,
        map: &GainMap,
        camera: &[u8],
        width: u32,
        height: u32,
        out: &mut Vec<u8>,
    ) -> Result<(), CompositeError> {
        self.apply_in(plan, map, camera, (width, height), out, false)
    }

    /// The frame's byte count, or why `map` and a frame of `bytes` bytes and this size do not
    /// fit `plan`.
    fn check_frame(
        plan: &CompositePlan,
        map: &GainMap,
        bytes: usize,
        (width, height): (u32, u32),
    ) -> Result<usize, CompositeError> {
        let expected = 3 * plan.width as usize * plan.height as usize;
        if (width, height) != (plan.width, plan.height) || bytes != expected {
            return Err(CompositeError::WrongSize {
                width: plan.width,
                height: plan.height,
                got_width: width,
                got_height: height,
                got_bytes: bytes,
                expected,
            });
        }
        if map.gains.len() != 3 * plan.influence_order.len()
            || map.scales.len() != map.gains.len()
            || map.object.len() != 3 * plan.object_order.len()
            || map.bands.len() + 1 != plan.band_runs.len()
        {
            return Err(CompositeError::WrongBlend {
                got: map.object.len() / 3,
                got_influence: map.gains.len() / 3,
                expected: plan.object_order.len(),
                expected_influence: plan.influence_order.len(),
            });
        }
        Ok(expected)
    }

    /// [`Compositor::apply_serial`] on the camera frame itself: only the active runs' bytes are
    /// read and written, the rest of the frame is already the output (the pipeline's
    /// compositor, which hands the camera's buffer on to the sink).
    ///
    /// # Errors
    /// As [`Compositor::apply`].
    pub fn apply_in_place(
        &self,
        plan: &CompositePlan,
        map: &GainMap,
        frame: &mut [u8],
        width: u32,
        height: u32,
    ) -> Result<(), CompositeError> {
        let _span = tracing::debug_span!("apply_in_place").entered();
        Self::check_frame(plan, map, frame.len(), (width, height))?;
        let (table, kernel) = (ApplyTable::get(), LookupKernel::get());
        for r in map.bands.iter().flatten() {
            let (o, len, d) = (
                3 * r.start as usize,
                3 * r.len as usize,
                3 * r.data as usize,
            );
            let bytes = &mut frame[o..o + len];
            if r.object {
                bytes.copy_from_slice(&map.object[d..d + len]);
            } else {
                table.apply_in_place_with(
                    kernel,
                    bytes,
                    &map.gains[d..d + len],
                    &map.scales[d..d + len],
                );
            }
        }
        Ok(())
    }

    fn apply_in(
        &self,
        plan: &CompositePlan,
        map: &GainMap,
        camera: &[u8],
        (width, height): (u32, u32),
        out: &mut Vec<u8>,
        parallel: bool,
    ) -> Result<(), CompositeError> {
        let _span = tracing::debug_span!("apply").entered();
        let expected = Self::check_frame(plan, map, camera.len(), (width, height))?;
        out.resize(expected, 0);
        let band_bytes = 3 * plan.width as usize * BAND_ROWS;
        let table = ApplyTable::get();
        let kernel = LookupKernel::get();
        // Each band: the camera's bytes between the active runs copied, each run written once
        // (the object's bytes, or the camera's through the gains).
        let band = |(b, (dst, src)): (usize, (&mut [u8], &[u8]))| {
            let base = b * band_bytes;
            let mut done = 0;
            for r in &map.bands[b] {
                let o = 3 * r.start as usize - base;
                let (len, d) = (3 * r.len as usize, 3 * r.data as usize);
                dst[done..o].copy_from_slice(&src[done..o]);
                let (dst, src) = (&mut dst[o..o + len], &src[o..o + len]);
                if r.object {
                    dst.copy_from_slice(&map.object[d..d + len]);
                } else {
                    table.apply_with(
                        kernel,
                        src,
                        dst,
                        &map.gains[d..d + len],
                        &map.scales[d..d + len],
                    );
                }
                done = o + len;
            }
            dst[done..].copy_from_slice(&src[done..]);
        };
        if parallel {
            out.par_chunks_mut(band_bytes)
                .zip(camera.par_chunks(band_bytes))
                .enumerate()
                .for_each(band);
        } else {
            out.chunks_mut(band_bytes)
                .zip(camera.chunks(band_bytes))
                .enumerate()
                .for_each(band);
        }
        Ok(())
    }
}
