//! The composite split by rate: what changes with the lighting is computed once per lighting
//! update, what changes with the camera once per frame.
//!
//! Between two lighting updates everything [`Compositor::composite`] computes except the camera
//! frame's own bytes is fixed: the object pixels' encoded bytes and each influence pixel's ratio
//! `g = I_o/I_s = 1 − D/S` (per channel). [`Compositor::gain_map`] computes both per update into a
//! [`GainMap`]; per camera frame [`Compositor::apply`] is only
//!
//! ```text
//! out = C;   out[object] = bytes;   out[influence] = encode(decode(C) · ĝ)
//! ```
//!
//! over runs of contiguous pixels in raster order (a [`CompositePlan`], built once per bundle), in
//! parallel over bands of rows, with no allocation.
//!
//! **Quantization.** `ĝ` is a `u16` *level* on a logarithmic scale, [`LEVELS_PER_OCTAVE`] levels
//! per octave from 2⁻¹³ to [`MAX_GAIN`] = 4 (headroom above 1 for a bake with interreflection,
//! where the object brightens the floor), plus level 0 for gains below 2⁻¹³. The output of a
//! level for each of the 256 camera codes is one table, [`ApplyTable`], `encode(decode(c)·g_l)`
//! computed once by the fixed-point power arithmetic of [`super::power`] (within 0.03 of a code of
//! the real-valued encoder); per frame a channel is that arithmetic on 16 lanes with the level's
//! `K` (the map stores it beside the level), or one lookup `T[l][c]` where the CPU has no AVX2:
//! the same bytes.
//!
//! Error: adjacent levels are 2^(1/136) apart (0.51 %), so `|ĝ/g − 1| ≤ 0.26 %`, less than a third
//! of the narrowest 8-bit sRGB code's relative width (0.88 %, at code 255); with the arithmetic's
//! 0.03 of a code the value a channel is rounded from lies within 0.32 of a code of the exact
//! one, so the output differs from [`Compositor::composite`] by at most one code value, and only
//! where the exact value lies near a threshold. Below 2⁻¹³, `decode(c)·g` is under code 1's
//! threshold (1.5e-4) for every `c`: level 0 gives 0, exact.
//!
//! **Only where the light changes a code.** A level whose row of the table is the identity
//! (`encode(decode(c)·g_l) = c` for every `c`: gains within about ±0.44 % of 1) is stored as
//! [`GAIN_ONE`], the level of exactly 1, which changes no byte; each update lists the *active* runs,
//! those with a gain that does change something: the object's shadow and penumbra, not the whole
//! floor it could ever shade. Per frame only they are looked up; the rest is the copy.

use super::kernel::LookupKernel;
use super::levels::GAIN_ONE;
use super::plan::{BRIDGE_PIXELS, CompositePlan, Run};
use super::ratio::ratio_levels;
use super::table::ApplyTable;
use super::{CompositeError, Compositor, shadow_ratio};
use crate::blend::BlendSums;
use crate::bundle::Bundle;
use rayon::prelude::*;

/// Per lighting update: the gains of the influence pixels and the object pixels' bytes, both in
/// the plan's raster order, and the runs a camera frame must be computed on.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GainMap {
    /// Gain level per influence pixel and channel ([`GAIN_ONE`] where no code changes).
    pub gains: Vec<u16>,
    /// Each level's `K` ([`ApplyTable::scale`]) for the per-frame arithmetic; filled by
    /// [`GainMap::index_active`].
    pub scales: Vec<u16>,
    /// sRGB bytes per object pixel and channel.
    pub object: Vec<u8>,
    /// Per band of rows: its object runs and its influence runs with a gain other than one, in
    /// raster order.
    pub(super) bands: Vec<Vec<Run>>,
}

impl GainMap {
    /// List the runs a frame must be computed on from `gains` and `object` (filled in `plan`'s
    /// order): every object run, and each influence run's stretches of pixels with a level other
    /// than [`GAIN_ONE`]; and fill `scales` from `gains`. The GPU path calls it on the levels it
    /// read back; [`Compositor::gain_map`] writes the scales with the levels and indexes the runs
    /// alone ([`GainMap::index_runs`]).
    ///
    /// # Panics
    /// If `gains` does not hold three levels per influence pixel of `plan`.
    pub fn index_active(&mut self, plan: &CompositePlan) {
        self.index(plan, true);
    }

    /// [`index_active`](Self::index_active) without the scales (`scales` already holds
    /// [`ApplyTable::scale`] of every level).
    ///
    /// # Panics
    /// As [`index_active`](Self::index_active), and if `scales` is not as long as `gains`.
    pub fn index_runs(&mut self, plan: &CompositePlan) {
        assert_eq!(self.scales.len(), self.gains.len(), "levels and scales");
        self.index(plan, false);
    }

    fn index(&mut self, plan: &CompositePlan, with_scales: bool) {
        assert_eq!(self.gains.len(), 3 * plan.influence_order.len());
        // Per band in parallel: the runs split into their stretches of pixels with some gain
        // other than one (the buffers are kept from update to update).
        self.bands.resize_with(plan.band_runs.len() - 1, Vec::new);
        self.scales.resize(self.gains.len(), 0);
        let table = ApplyTable::get();
        let gains = &self.gains;
        // Each band's own stretch of `scales` (its influence pixels are contiguous in raster order).
        let mut parts = Vec::with_capacity(self.bands.len());
        let mut rest: &mut [u16] = &mut self.scales;
        for w in plan.band_influence.windows(2) {
            let (head, tail) = rest.split_at_mut(3 * (w[1] - w[0]) as usize);
            parts.push(head);
            rest = tail;
        }
        self.bands
            .par_iter_mut()
            .zip(parts)
            .enumerate()
            .for_each(|(b, (active, scales))| {
                active.clear();
                let first = 3 * plan.band_influence[b] as usize;
                for r in &plan.runs[plan.band_runs[b] as usize..plan.band_runs[b + 1] as usize] {
                    if r.object {
                        active.push(*r);
                        continue;
                    }
                    let px = &gains[3 * r.data as usize..3 * (r.data + r.len) as usize];
                    stretches(r, px, active);
                }
                if !with_scales {
                    return;
                }
                // Each level's K: outside the stretches every level is GAIN_ONE's.
                scales.fill(table.scale(GAIN_ONE));
                let kernel = LookupKernel::get();
                for r in active.iter().filter(|r| !r.object) {
                    let at = 3 * r.data as usize;
                    let n = 3 * r.len as usize;
                    table.scales_of(kernel, &gains[at..at + n], &mut scales[at - first..][..n]);
                }
            });
    }

    /// Active runs (object and influence) a frame is computed on.
    pub fn active_runs(&self) -> usize {
        self.bands.iter().map(Vec::len).sum()
    }

    /// Influence pixels whose gain changes some code (what a frame is computed on besides the
    /// object).
    pub fn active_influence_pixels(&self) -> usize {
        self.bands
            .iter()
            .flatten()
            .filter(|r| !r.object)
            .map(|r| r.len as usize)
            .sum()
    }
}

/// The stretches of influence run `r` (levels `px`, three per pixel) with some level other than
/// [`GAIN_ONE`], appended to `active`. A stretch runs on across up to [`BRIDGE_PIXELS`] identity
/// pixels: the arithmetic gives them their own bytes back (GAIN_ONE's row is the identity) for
/// less than a run's own cost. Eight identity pixels are taken at once (most of a lit floor), and
/// eight that all change a code (most of a shadow); the same stretches as
/// `stretches_one_by_one` (the tests' oracle).
fn stretches(r: &Run, px: &[u16], active: &mut Vec<Run>) {
    let identity = |g: &[u16]| g.iter().fold(true, |all, &l| all & (l == GAIN_ONE));
    let mut open: Option<Run> = None;
    let mut idle = 0;
    let mut i = 0;
    while i < r.len {
        let at = 3 * i as usize;
        if i + 8 <= r.len && identity(&px[at..at + 24]) {
            // No stretch to extend; or one they bridge; or one whose bridge runs out among them.
            if open.is_some() {
                if idle + 8 <= BRIDGE_PIXELS {
                    idle += 8;
                } else {
                    active.extend(open.take());
                    idle = 0;
                }
            }
            i += 8;
            continue;
        }
        if i + 8 <= r.len && px[at..at + 24].chunks_exact(3).all(|g| !identity(g)) {
            // Eight pixels that all change some code (most of a shadow): one stretch goes on
            // across them, or starts at the first.
            match open.as_mut() {
                Some(o) => o.len += idle + 8,
                None => {
                    open = Some(Run {
                        start: r.start + i,
                        len: 8,
                        data: r.data + i,
                        object: false,
                    })
                }
            }
            idle = 0;
            i += 8;
            continue;
        }
        step(
            r,
            i,
            !identity(&px[at..at + 3]),
            &mut open,
            &mut idle,
            active,
        );
        i += 1;
    }
    active.extend(open);
}

/// One pixel `i` of run `r` (`on`: some level other than one) against the open stretch.
fn step(r: &Run, i: u32, on: bool, open: &mut Option<Run>, idle: &mut u32, active: &mut Vec<Run>) {
    match (open.as_mut(), on) {
        (Some(o), true) => {
            o.len += *idle + 1;
            *idle = 0;
        }
        (None, true) => {
            *open = Some(Run {
                start: r.start + i,
                len: 1,
                data: r.data + i,
                object: false,
            })
        }
        (Some(_), false) if *idle < BRIDGE_PIXELS => *idle += 1,
        (Some(_), false) => {
            active.extend(open.take());
            *idle = 0;
        }
        (None, false) => {}
    }
}

/// [`stretches`] a pixel at a time: the plain rule, the oracle of its tests.
#[cfg(test)]
fn stretches_one_by_one(r: &Run, px: &[u16], active: &mut Vec<Run>) {
    let (mut open, mut idle) = (None, 0);
    for (i, g) in (0..r.len).zip(px.chunks_exact(3)) {
        let on = g.iter().any(|&l| l != GAIN_ONE);
        step(r, i, on, &mut open, &mut idle, active);
    }
    active.extend(open);
}

impl Compositor {
    /// The lighting-rate half of the composite: `sums` (a blend of `bundle`) into `map`, in
    /// `plan`'s order. Object bytes are exactly [`Compositor::composite`]'s; gains are its ratios
    /// quantized (module docs).
    ///
    /// # Errors
    /// [`CompositeError::WrongBlend`] when `sums` or `plan` is not of this bundle.
    pub fn gain_map(
        &self,
        plan: &CompositePlan,
        bundle: &Bundle,
        sums: &BlendSums,
        map: &mut GainMap,
    ) -> Result<(), CompositeError> {
        let _span = tracing::debug_span!("gain_map").entered();
        let table = ApplyTable::get();
        let region = bundle.region();
        let (no, ni) = (region.object.len(), region.influence.len());
        if sums.object.len() != no
            || !(sums.object_radiance.is_empty() || sums.object_radiance.len() == no)
            || sums.unshadowed.len() != ni
            || sums.shadow.len() != ni
            || plan.object_order.len() != no
            || plan.influence_order.len() != ni
        {
            return Err(CompositeError::WrongBlend {
                got: sums.object.len(),
                got_influence: sums.unshadowed.len().min(sums.shadow.len()),
                expected: no,
                expected_influence: ni,
            });
        }
        // The object's bytes, in parallel over chunks of pixels (half a million at 4K).
        map.object.resize(3 * no, 0);
        map.object
            .par_chunks_mut(3 * 4096)
            .zip(plan.object_order.par_chunks(4096))
            .for_each(|(bytes, order)| {
                for (b, &k) in bytes.chunks_exact_mut(3).zip(order) {
                    let o = sums.object_at(k as usize, bundle.albedo(false, k as usize));
                    for c in 0..3 {
                        let v = o[c];
                        b[c] = if v.is_finite() {
                            self.encoder.encode(v)
                        } else {
                            0
                        };
                    }
                }
            });
        // In parallel over rows of blocks, each read in storage order (its tiles are contiguous:
        // the sums stream instead of jumping from tile to tile along each raster row) and
        // written to its own range of the raster-ordered map: a division and the level per
        // channel.
        map.gains.resize(3 * ni, 0);
        map.scales.resize(3 * ni, 0);
        let mut jobs = Vec::with_capacity(plan.influence_rows.len());
        let (mut rest, mut rest_k): (&mut [u16], &mut [u16]) = (&mut map.gains, &mut map.scales);
        for (storage, raster) in &plan.influence_rows {
            let (head, tail) = rest.split_at_mut(3 * raster.len());
            let (head_k, tail_k) = rest_k.split_at_mut(3 * raster.len());
            jobs.push((storage.clone(), raster.start, head, head_k));
            (rest, rest_k) = (tail, tail_k);
        }
        let slot = &plan.influence_slot;
        jobs.into_par_iter()
            .for_each_init(Vec::new, |slots, (storage, first, gains, scales)| {
                slots.clear();
                slots.extend(slot[storage.clone()].iter().map(|&i| i - first as u32));
                let (d, s) = (&sums.shadow[storage.clone()], &sums.unshadowed[storage]);
                match self.shadow_colour {
                    None => ratio_levels(LookupKernel::get(), (gains, scales), slots, d, s),
                    Some(gamma) => {
                        for ((&i, d), s) in slots.iter().zip(d).zip(s) {
                            let q = shadow_ratio(
                                crate::color::luminance(glam::Vec3::from(*d)),
                                crate::color::luminance(glam::Vec3::from(*s)),
                            );
                            for c in 0..3 {
                                let l = table.level(q.powf(gamma[c]));
                                gains[3 * i as usize + c] = l;
                                scales[3 * i as usize + c] = table.scale(l);
                            }
                        }
                    }
                }
            });
        // The levels' scales are written beside them: the runs alone are left to index.
        map.index_runs(plan);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{hash4, unit_pair};

    #[test]
    fn stretches_eight_at_a_time_are_the_plain_rules() {
        // Runs of identity pixels with active pixels scattered at densities from none to all,
        // and in clusters separated by gaps around the bridge (BRIDGE_PIXELS ± a few), at
        // lengths around multiples of eight.
        for seed in 0..400u64 {
            let len = 1 + (hash4(seed, 0, 0, 9) % 300) as u32;
            let density = unit_pair(hash4(seed, 1, 0, 9)).0;
            let period = 8 + (hash4(seed, 2, 0, 9) % 60) as u32;
            let mut px = vec![GAIN_ONE; 3 * len as usize];
            for i in 0..len {
                let (u, v) = unit_pair(hash4(seed, 3, u64::from(i), 9));
                let clustered = (i % period) < 3 && seed % 2 == 0;
                if u < density || clustered {
                    px[3 * i as usize + (v * 3.0) as usize % 3] = GAIN_ONE - 5;
                }
            }
            let r = Run {
                start: 1000 + seed as u32,
                len,
                data: 7,
                object: false,
            };
            let (mut fast, mut plain) = (Vec::new(), Vec::new());
            stretches(&r, &px, &mut fast);
            stretches_one_by_one(&r, &px, &mut plain);
            assert_eq!(fast, plain, "seed {seed}: len {len} density {density}");
        }
    }
}
