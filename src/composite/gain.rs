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

use super::{CompositeError, Compositor, power, shadow_ratio};
use crate::blend::BlendSums;
use crate::bundle::Bundle;
use rayon::prelude::*;

/// Levels per octave of gain.
pub const LEVELS_PER_OCTAVE: u32 = 136;

/// Octaves below 1 of the lowest non-zero level (2⁻¹³).
const OCTAVES_BELOW: u32 = 13;

/// Largest gain a [`GainMap`] holds (larger ones clamp to it).
pub const MAX_GAIN: f32 = 4.0;

/// The level of gain 1.
pub const GAIN_ONE: u16 = (1 + OCTAVES_BELOW * LEVELS_PER_OCTAVE) as u16;

/// The highest level (gain [`MAX_GAIN`]).
pub const TOP_LEVEL: u16 = GAIN_ONE + 2 * LEVELS_PER_OCTAVE as u16;

/// The gain of level `l` (0 for level 0).
pub fn gain_of_level(l: u16) -> f32 {
    if l == 0 {
        return 0.0;
    }
    let octaves = (f64::from(l) - f64::from(GAIN_ONE)) / f64::from(LEVELS_PER_OCTAVE);
    2f64.powf(octaves) as f32
}

/// The level nearest to `g` on the log scale (the boundary between levels `l` and `l + 1` at
/// gain `2^((l + ½ − GAIN_ONE)/136)`), clamped to `0..=TOP_LEVEL`; NaN gives [`GAIN_ONE`], as
/// [`shadow_ratio`] does. Exact and without a logarithm: within an octave (the float's exponent)
/// the level is the number of boundaries below the mantissa, read from a table by the mantissa's
/// top 12 bits; a bucket (2¹¹ mantissa units) is narrower than the gap between two boundaries
/// (≥ 2²³·ln 2/136/2 ≈ 21000 units), so at most one boundary falls inside it and one comparison
/// finishes the job.
#[inline]
pub fn quantize_gain(g: f32) -> u16 {
    if g.is_nan() {
        return GAIN_ONE;
    }
    if g < f32::MIN_POSITIVE {
        return 0;
    }
    let t = LevelIndex::get();
    let bits = g.min(MAX_GAIN).to_bits();
    let octave = (bits >> 23) as i32 - 127;
    let m = bits & 0x7f_ffff;
    let bucket = (m >> LevelIndex::SHIFT) as usize;
    let within = i32::from(t.below[bucket]) + i32::from(m >= t.boundary[bucket]);
    let l = i32::from(GAIN_ONE) + octave * LEVELS_PER_OCTAVE as i32 + within;
    l.clamp(0, i32::from(TOP_LEVEL)) as u16
}

/// The level boundaries within an octave, by mantissa bucket ([`quantize_gain`]).
struct LevelIndex {
    /// Boundaries at or below each bucket's first mantissa.
    below: Vec<u16>,
    /// The same as 32-bit words (for gathers).
    below32: Vec<u32>,
    /// The mantissa of the boundary inside the bucket (`u32::MAX`: none).
    boundary: Vec<u32>,
}

impl LevelIndex {
    const SHIFT: u32 = 11;

    fn get() -> &'static Self {
        static INDEX: std::sync::OnceLock<LevelIndex> = std::sync::OnceLock::new();
        INDEX.get_or_init(|| {
            let n = LEVELS_PER_OCTAVE;
            // Mantissas (of 2²³) of the boundaries k + ½, k = 0..n-1, within [1, 2).
            let bounds: Vec<u32> = (0..n)
                .map(|k| {
                    let x = 2f64.powf((f64::from(k) + 0.5) / f64::from(n)) - 1.0;
                    (x * f64::from(1u32 << 23)).ceil() as u32
                })
                .collect();
            let buckets = 1usize << (23 - Self::SHIFT);
            let mut below = vec![0u16; buckets];
            let mut boundary = vec![u32::MAX; buckets];
            for (b, (lo, inside)) in below.iter_mut().zip(&mut boundary).enumerate() {
                let start = (b as u32) << Self::SHIFT;
                let end = start + (1 << Self::SHIFT);
                *lo = bounds.iter().filter(|&&x| x <= start).count() as u16;
                if let Some(&x) = bounds.iter().find(|&&x| x > start && x < end) {
                    *inside = x;
                }
            }
            let below32 = below.iter().map(|&b| u32::from(b)).collect();
            Self {
                below,
                below32,
                boundary,
            }
        })
    }
}

/// Bytes of the [`ApplyTable`]: 256 codes per level, and 4 of padding so that a 4-byte gather
/// of the last entry stays inside it.
pub(super) const TABLE_BYTES: usize = 256 * (TOP_LEVEL as usize + 1) + 4;

/// `encode(decode(c)·g_l)` for every level `l` and code `c`, by the integer arithmetic of
/// [`super::power`] (in both toes too: within 0.03 of a code of the real-valued encoder), each
/// level's `K` for that arithmetic, and which levels change no code.
#[derive(Debug)]
pub struct ApplyTable {
    /// `out[256·l + c]` (a fixed size, so that a clamped index needs no bounds check).
    out: Box<[u8; TABLE_BYTES]>,
    /// Whether level `l`'s row is the identity.
    identity: Vec<bool>,
    /// The gains, `lo..=hi`, that [`quantize_gain`] maps to identity levels around 1: a gain
    /// there is [`GAIN_ONE`] without quantizing it.
    unit: (f32, f32),
    /// Per level, the level a map stores (GAIN_ONE for an identity level), as 32-bit words.
    stored32: Vec<u32>,
    /// Per level, `K = round(2¹⁵·g_l^(1/2.4))` ([`super::power`]).
    scales: Vec<u16>,
    /// The power arithmetic's constants.
    power: &'static power::PowerTables,
}

impl ApplyTable {
    /// The table (built once, 0.5 MB).
    pub fn get() -> &'static Self {
        static TABLE: std::sync::OnceLock<ApplyTable> = std::sync::OnceLock::new();
        TABLE.get_or_init(|| {
            let levels = usize::from(TOP_LEVEL) + 1;
            let mut out: Box<[u8; TABLE_BYTES]> = vec![0u8; TABLE_BYTES]
                .into_boxed_slice()
                .try_into()
                .expect("the table's size");
            let mut identity = vec![false; levels];
            let scales: Vec<u16> = (0..levels)
                .map(|l| power::scale_of_gain(gain_of_level(l as u16)))
                .collect();
            let power = power::PowerTables::get();
            for (l, row) in out.chunks_exact_mut(256).take(levels).enumerate() {
                for (c, o) in row.iter_mut().enumerate() {
                    *o = power.code(c as u8, scales[l]);
                }
                identity[l] = row.iter().enumerate().all(|(c, &o)| usize::from(o) == c);
            }
            // The run of identity levels around 1, and the gains that quantize into it (the
            // quantizer is monotone: bisect on the bits of positive floats, which order alike).
            let (mut a, mut b) = (GAIN_ONE, GAIN_ONE);
            while a > 0 && identity[usize::from(a - 1)] {
                a -= 1;
            }
            while b < TOP_LEVEL && identity[usize::from(b + 1)] {
                b += 1;
            }
            let first = |pred: &dyn Fn(f32) -> bool| {
                // The smallest positive float (by bits) for which `pred` holds; `pred` monotone.
                let (mut lo, mut hi) = (0u32, MAX_GAIN.to_bits());
                while lo < hi {
                    let mid = lo + (hi - lo) / 2;
                    if pred(f32::from_bits(mid)) {
                        hi = mid
                    } else {
                        lo = mid + 1
                    }
                }
                f32::from_bits(lo)
            };
            let lo = first(&|g| quantize_gain(g) >= a);
            let above = first(&|g| quantize_gain(g) > b);
            let hi = f32::from_bits(above.to_bits() - 1);
            let stored32 = (0..=TOP_LEVEL)
                .map(|l| {
                    u32::from(if identity[usize::from(l)] {
                        GAIN_ONE
                    } else {
                        l
                    })
                })
                .collect();
            Self {
                out,
                identity,
                unit: (lo, hi),
                stored32,
                scales,
                power,
            }
        })
    }

    /// The level a gain is stored as: [`GAIN_ONE`] for a level that changes no code, else its
    /// [`quantize_gain`] level.
    #[inline]
    pub fn level(&self, g: f32) -> u16 {
        if g >= self.unit.0 && g <= self.unit.1 {
            return GAIN_ONE;
        }
        let q = quantize_gain(g);
        if self.is_identity(q) { GAIN_ONE } else { q }
    }

    /// The output byte of camera code `c` at level `l`.
    #[inline]
    pub fn apply(&self, l: u16, c: u8) -> u8 {
        self.out[(usize::from(l.min(TOP_LEVEL)) << 8) | usize::from(c)]
    }

    /// Whether level `l` changes no code.
    pub fn is_identity(&self, l: u16) -> bool {
        self.identity[usize::from(l)]
    }

    /// The whole table, `256·l + c` (for an upload), with its 4 bytes of padding.
    pub fn bytes(&self) -> &[u8] {
        &self.out[..]
    }

    /// The `K` of level `l` (levels above [`TOP_LEVEL`] read as it): what a [`GainMap`] stores
    /// beside each level for the power arithmetic.
    #[inline]
    pub fn scale(&self, l: u16) -> u16 {
        self.scales[usize::from(l.min(TOP_LEVEL))]
    }

    /// `out[i] = T[levels[i]][camera[i]]` for every `i`, with the fastest [`LookupKernel`] this
    /// CPU has (probed once); `scales[i]` is [`ApplyTable::scale`] of `levels[i]`. Levels above
    /// [`TOP_LEVEL`] read as it.
    ///
    /// # Panics
    /// If the slices' lengths differ.
    pub fn apply_slice(&self, camera: &[u8], out: &mut [u8], levels: &[u16], scales: &[u16]) {
        self.apply_with(LookupKernel::get(), camera, out, levels, scales);
    }

    /// [`ApplyTable::apply_slice`] with a given kernel (for comparing them).
    ///
    /// # Panics
    /// If the slices' lengths differ.
    pub fn apply_with(
        &self,
        kernel: LookupKernel,
        camera: &[u8],
        out: &mut [u8],
        levels: &[u16],
        scales: &[u16],
    ) {
        let n = camera.len();
        assert!(
            out.len() == n && levels.len() == n && scales.len() == n,
            "slices of different lengths"
        );
        match kernel.0 {
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2 => {
                out.copy_from_slice(camera);
                // SAFETY: a `LookupKernel` of `Avx2` is only made by `LookupKernel::available`,
                // after the CPU was found to have AVX2; the slices have one length.
                unsafe { avx2::apply(&self.out, out, levels) }
            }
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2Power => {
                // SAFETY: as for `Avx2`; the lengths were checked above.
                unsafe { power::avx2::apply(self.power, camera, out, scales) }
            }
            Lookup::Portable => self.apply_portable(camera, out, levels),
        }
    }

    /// [`ApplyTable::apply_slice`] one lookup at a time (the oracle of the vector kernels).
    ///
    /// # Panics
    /// If the slices' lengths differ.
    pub fn apply_portable(&self, camera: &[u8], out: &mut [u8], levels: &[u16]) {
        assert!(out.len() == camera.len() && levels.len() == camera.len());
        for ((o, &c), &l) in out.iter_mut().zip(camera).zip(levels) {
            *o = self.apply(l, c);
        }
    }

    /// `bytes[i] = T[levels[i]][bytes[i]]` in place: [`ApplyTable::apply_with`] without a second
    /// buffer.
    ///
    /// # Panics
    /// If the slices' lengths differ.
    pub fn apply_in_place_with(
        &self,
        kernel: LookupKernel,
        bytes: &mut [u8],
        levels: &[u16],
        scales: &[u16],
    ) {
        let n = bytes.len();
        assert!(
            levels.len() == n && scales.len() == n,
            "slices of different lengths"
        );
        match kernel.0 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an `Avx2` kernel exists only where the CPU has AVX2; one length.
            Lookup::Avx2 => unsafe { avx2::apply(&self.out, bytes, levels) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as for `Avx2`.
            Lookup::Avx2Power => unsafe { power::avx2::apply_in_place(self.power, bytes, scales) },
            Lookup::Portable => {
                for (b, &l) in bytes.iter_mut().zip(levels) {
                    *b = self.apply(l, *b);
                }
            }
        }
    }

    /// The identity flag of every level (for an upload).
    pub fn identities(&self) -> &[bool] {
        &self.identity
    }
}

/// Which implementation runs the per-frame lookups `T[l][c]`: the power arithmetic on 16 lanes
/// with gathers for groups in the output toe (`avx2-power`, [`super::power`]), gathers of 8 alone
/// (`avx2`), or one lookup at a time (`portable`). (16-lane AVX-512 gathers measured no faster
/// than AVX2's, 0.19 against 0.20 ns a channel on a Xeon with both: the gather unit is the limit,
/// not the lanes; the arithmetic needs none.) Only [`LookupKernel::available`]
/// makes the vector one, after probing the CPU, so its instructions never run where they do not
/// exist. `RELIGHT_KERNEL=portable` forces the portable kernel, as for the blend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LookupKernel(Lookup);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lookup {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx2Power,
}

impl LookupKernel {
    /// Every kernel this CPU can run, the portable one first and the fastest last.
    pub fn available() -> Vec<LookupKernel> {
        #[allow(unused_mut)]
        let mut all = vec![LookupKernel(Lookup::Portable)];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            all.push(LookupKernel(Lookup::Avx2));
            all.push(LookupKernel(Lookup::Avx2Power));
        }
        all
    }

    /// The kernel of this process: the fastest available, unless `RELIGHT_KERNEL=portable`.
    pub fn get() -> LookupKernel {
        static KERNEL: std::sync::OnceLock<LookupKernel> = std::sync::OnceLock::new();
        *KERNEL.get_or_init(|| {
            if crate::blend::kernel::Kernel::get() == crate::blend::kernel::Kernel::Portable {
                LookupKernel(Lookup::Portable)
            } else {
                *Self::available().last().expect("the portable kernel")
            }
        })
    }

    /// Its name: `portable`, `avx2` (gathers) or `avx2-power`.
    pub fn name(self) -> &'static str {
        match self.0 {
            Lookup::Portable => "portable",
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2 => "avx2",
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2Power => "avx2-power",
        }
    }
}

/// `gains[3 slots[j] + c] = level(shadow_ratio(shadow[j][c], unshadowed[j][c]))` for every `j`:
/// the gain map's levels of pixels read in order and written where `slots` says, with `kernel`
/// (AVX2: eight pixels' channel at a time, the ratio, its guard and the exact quantization as
/// selects and gathers; bit for bit the portable one).
///
/// # Panics
/// If `shadow` or `unshadowed` is shorter than `slots`, or a slot is outside `gains`.
pub fn ratio_levels(
    kernel: LookupKernel,
    gains: &mut [u16],
    slots: &[u32],
    shadow: &[[f32; 3]],
    unshadowed: &[[f32; 3]],
) {
    assert!(shadow.len() >= slots.len() && unshadowed.len() >= slots.len());
    assert!(
        slots.iter().all(|&i| 3 * i as usize + 2 < gains.len()),
        "slot outside the map"
    );
    let table = ApplyTable::get();
    let portable = |gains: &mut [u16], from: usize| {
        for j in from..slots.len() {
            let (d, s, i) = (shadow[j], unshadowed[j], 3 * slots[j] as usize);
            for c in 0..3 {
                gains[i + c] = table.level(shadow_ratio(d[c], s[c]));
            }
        }
    };
    match kernel.0 {
        #[cfg(target_arch = "x86_64")]
        Lookup::Avx2 | Lookup::Avx2Power => {
            let body = slots.len() - slots.len() % 8;
            let t = LevelIndex::get();
            // SAFETY: an `Avx2` kernel exists only after the CPU was found to have AVX2; the
            // slots were checked against `gains` above, the sums are at least `body` long, and
            // the tables' bounds are the function's own asserts.
            unsafe {
                avx2_levels::levels(
                    gains,
                    &slots[..body],
                    (&shadow[..body], &unshadowed[..body]),
                    (&t.below32, &t.boundary, &table.stored32),
                )
            };
            portable(gains, body);
        }
        Lookup::Portable => portable(gains, 0),
    }
}

/// The tables of [`quantize_gain`] (for an upload): per mantissa bucket (its top 12 bits) the
/// level boundaries below it and the boundary inside it (`u32::MAX`: none).
pub fn level_tables() -> (&'static [u16], &'static [u32]) {
    let t = LevelIndex::get();
    (&t.below, &t.boundary)
}

/// Rows per parallel band of [`Compositor::apply`]: bands of a 640-pixel row are 30 KB, big enough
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
struct Run {
    /// First pixel (`y·width + x`).
    start: u32,
    /// Pixels.
    len: u32,
    /// Index of its first pixel among its class's pixels in raster order.
    data: u32,
    /// Object (true) or influence pixels.
    object: bool,
}

/// The raster layout of a bundle's region: its pixels as runs per row, and where each pixel sits
/// in the bundle's storage order. Built once per bundle.
#[derive(Debug, Clone)]
pub struct CompositePlan {
    width: u32,
    height: u32,
    runs: Vec<Run>,
    /// `band_runs[b]..band_runs[b + 1]` are the runs of band `b` ([`BAND_ROWS`] rows).
    band_runs: Vec<u32>,
    /// `band_influence[b]..band_influence[b + 1]`: the influence pixels (raster order) of band `b`.
    band_influence: Vec<u32>,
    /// Storage index of each object pixel, in raster order.
    object_order: Vec<u32>,
    /// Storage index of each influence pixel, in raster order.
    influence_order: Vec<u32>,
    /// Raster index (among influence pixels) of each influence pixel, in storage order.
    influence_slot: Vec<u32>,
    /// The influence set's rows of blocks: a contiguous storage range (its tiles) and the
    /// contiguous raster range holding the same pixels; together they cover both orders.
    influence_rows: Vec<(std::ops::Range<usize>, std::ops::Range<usize>)>,
}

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
    bands: Vec<Vec<Run>>,
}

impl GainMap {
    /// List the runs a frame must be computed on from `gains` and `object` (filled in `plan`'s
    /// order): every object run, and each influence run's stretches of pixels with a level other
    /// than [`GAIN_ONE`]; and fill `scales` from `gains`. [`Compositor::gain_map`] calls it; so
    /// does the GPU path, on the levels it read back.
    ///
    /// # Panics
    /// If `gains` does not hold three levels per influence pixel of `plan`.
    pub fn index_active(&mut self, plan: &CompositePlan) {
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
                let band_gains = &gains[first..first + scales.len()];
                for (k, &l) in scales.iter_mut().zip(band_gains) {
                    *k = table.scale(l);
                }
                for r in &plan.runs[plan.band_runs[b] as usize..plan.band_runs[b + 1] as usize] {
                    if r.object {
                        active.push(*r);
                        continue;
                    }
                    let px = &gains[3 * r.data as usize..3 * (r.data + r.len) as usize];
                    // A stretch runs on across up to BRIDGE_PIXELS identity pixels: the
                    // arithmetic gives them their own bytes back (GAIN_ONE's row is the
                    // identity) for less than a run's own cost.
                    let mut open: Option<Run> = None;
                    let mut idle = 0;
                    for (i, g) in (0..r.len).zip(px.chunks_exact(3)) {
                        let on = g[0] != GAIN_ONE || g[1] != GAIN_ONE || g[2] != GAIN_ONE;
                        match (&mut open, on) {
                            (Some(o), true) => {
                                o.len += idle + 1;
                                idle = 0;
                            }
                            (None, true) => {
                                open = Some(Run {
                                    start: r.start + i,
                                    len: 1,
                                    data: r.data + i,
                                    object: false,
                                })
                            }
                            (Some(_), false) if idle < BRIDGE_PIXELS => idle += 1,
                            (Some(_), false) => {
                                active.extend(open.take());
                                idle = 0;
                            }
                            (None, false) => {}
                        }
                    }
                    active.extend(open);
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
        let mut jobs = Vec::with_capacity(plan.influence_rows.len());
        let mut rest: &mut [u16] = &mut map.gains;
        for (storage, raster) in &plan.influence_rows {
            let (head, tail) = rest.split_at_mut(3 * raster.len());
            jobs.push((storage.clone(), raster.start, head));
            rest = tail;
        }
        let slot = &plan.influence_slot;
        jobs.into_par_iter()
            .for_each_init(Vec::new, |slots, (storage, first, gains)| {
                slots.clear();
                slots.extend(slot[storage.clone()].iter().map(|&i| i - first as u32));
                let (d, s) = (&sums.shadow[storage.clone()], &sums.unshadowed[storage]);
                match self.shadow_colour {
                    None => ratio_levels(LookupKernel::get(), gains, slots, d, s),
                    Some(gamma) => {
                        for ((&i, d), s) in slots.iter().zip(d).zip(s) {
                            let q = shadow_ratio(
                                crate::color::luminance(glam::Vec3::from(*d)),
                                crate::color::luminance(glam::Vec3::from(*s)),
                            );
                            for c in 0..3 {
                                gains[3 * i as usize + c] = table.level(q.powf(gamma[c]));
                            }
                        }
                    }
                }
            });
        map.index_active(plan);
        Ok(())
    }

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

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2 {
    use super::{TABLE_BYTES, TOP_LEVEL};
    use std::arch::x86_64::*;

    /// 8 channels per step: widen the 8 camera bytes and 8 levels to 32 bits, index
    /// `256·min(l, TOP_LEVEL) + c`, gather 4 bytes at each index, keep the low byte, narrow back;
    /// the last `n % 8` in scalar code.
    ///
    /// # Safety
    /// The CPU must support AVX2; `bytes` and `levels` must have one length.
    #[target_feature(enable = "avx2")]
    pub unsafe fn apply(table: &[u8; TABLE_BYTES], bytes: &mut [u8], levels: &[u16]) {
        let n = bytes.len();
        assert_eq!(levels.len(), n);
        let body = n - n % 8;
        let top = _mm256_set1_epi32(i32::from(TOP_LEVEL));
        let low = _mm256_set1_epi32(0xff);
        let mut j = 0;
        while j < body {
            // SAFETY: j + 8 <= n, so the 8-byte and 16-byte loads and the 8-byte store stay inside
            // `bytes` and `levels`; every gather index is at most 256·TOP_LEVEL + 255, and a 4-byte
            // read there ends inside the table's 4 bytes of padding.
            unsafe {
                let c = _mm256_cvtepu8_epi32(_mm_loadl_epi64(bytes.as_ptr().add(j).cast()));
                let l = _mm256_cvtepu16_epi32(_mm_loadu_si128(levels.as_ptr().add(j).cast()));
                let idx = _mm256_or_si256(_mm256_slli_epi32(_mm256_min_epu32(l, top), 8), c);
                let g = _mm256_and_si256(
                    _mm256_i32gather_epi32(table.as_ptr().cast::<i32>(), idx, 1),
                    low,
                );
                // 8 × u32 → 8 × u8: pack to u16 (per 128-bit lane), gather the lanes, pack to u8.
                let w = _mm256_packus_epi32(g, g);
                let w = _mm256_permute4x64_epi64(w, 0b00_00_10_00);
                let b = _mm_packus_epi16(_mm256_castsi256_si128(w), _mm256_castsi256_si128(w));
                _mm_storel_epi64(bytes.as_mut_ptr().add(j).cast(), b);
            }
            j += 8;
        }
        for k in body..n {
            let l = usize::from(levels[k].min(TOP_LEVEL));
            bytes[k] = table[(l << 8) | usize::from(bytes[k])];
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2_levels {
    use super::{GAIN_ONE, LEVELS_PER_OCTAVE, LevelIndex, MAX_GAIN, TOP_LEVEL};
    use crate::composite::MIN_UNSHADOWED;
    use std::arch::x86_64::*;

    /// [`super::ratio_levels`] on 8 pixels at a time, channel by channel: `d` and `s` gathered
    /// (index `3k + c`), `r = clamp(1 − d/s, 0, MAX_GAIN)` where `s > MIN_UNSHADOWED` and both are
    /// finite, else 1; the level from the exponent and the mantissa bucket's tables, clamped;
    /// 0 below the smallest normal; then the stored level.
    ///
    /// # Safety
    /// The CPU must support AVX2; `slots.len()` is a multiple of 8 and at most the sums' length,
    /// every slot's three levels lie inside `gains`, `below` and `boundary` have one entry per
    /// mantissa bucket and `stored` one per level up to [`TOP_LEVEL`].
    #[target_feature(enable = "avx2")]
    pub unsafe fn levels(
        gains: &mut [u16],
        slots: &[u32],
        (shadow, unshadowed): (&[[f32; 3]], &[[f32; 3]]),
        (below, boundary, stored): (&[u32], &[u32], &[u32]),
    ) {
        assert_eq!(slots.len() % 8, 0);
        assert!(shadow.len() >= slots.len() && unshadowed.len() >= slots.len());
        assert!(slots.iter().all(|&i| 3 * i as usize + 2 < gains.len()));
        assert!(below.len() == 1 << (23 - LevelIndex::SHIFT) && boundary.len() == below.len());
        assert!(stored.len() > usize::from(TOP_LEVEL));
        let (dp, sp) = (
            shadow.as_ptr().cast::<f32>(),
            unshadowed.as_ptr().cast::<f32>(),
        );
        let one = _mm256_set1_ps(1.0);
        let zero = _mm256_setzero_ps();
        let inf = _mm256_set1_ps(f32::INFINITY);
        let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
        let min_s = _mm256_set1_ps(MIN_UNSHADOWED);
        let min_pos = _mm256_set1_ps(f32::MIN_POSITIVE);
        let max_gain = _mm256_set1_ps(MAX_GAIN);
        let mant = _mm256_set1_epi32(0x7f_ffff);
        let base = _mm256_set1_epi32(i32::from(GAIN_ONE) - 127 * LEVELS_PER_OCTAVE as i32);
        let per_octave = _mm256_set1_epi32(LEVELS_PER_OCTAVE as i32);
        let top = _mm256_set1_epi32(i32::from(TOP_LEVEL));
        let lane = _mm256_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21);
        for (b, chunk) in slots.chunks_exact(8).enumerate() {
            // SAFETY: the asserts above keep every gather inside its slice (`3(8b + lane) + c`
            // below `3 · slots.len()`, buckets below `below.len()`, levels clamped to
            // `0..=TOP_LEVEL`) and every write inside `gains`.
            unsafe {
                let k = _mm256_add_epi32(_mm256_set1_epi32(24 * b as i32), lane);
                for c in 0..3 {
                    let idx = _mm256_add_epi32(k, _mm256_set1_epi32(c));
                    let d = _mm256_i32gather_ps::<4>(dp, idx);
                    let s = _mm256_i32gather_ps::<4>(sp, idx);
                    // Finite: |x| < ∞ (false for NaN).
                    let fin = |x| _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(x, abs), inf);
                    let usable = _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_GT_OQ>(s, min_s),
                        _mm256_and_ps(fin(s), fin(d)),
                    );
                    let q = _mm256_sub_ps(one, _mm256_div_ps(d, s));
                    // clamp(q, 0, MAX_GAIN) as `f32::clamp` (q is finite where it is used).
                    let q = _mm256_min_ps(_mm256_max_ps(q, zero), max_gain);
                    let r = _mm256_blendv_ps(one, q, usable);
                    // quantize_gain(r): r is in [0, MAX_GAIN] here.
                    let x = _mm256_min_ps(_mm256_max_ps(r, min_pos), max_gain);
                    let bits = _mm256_castps_si256(x);
                    let exp = _mm256_srli_epi32::<23>(bits);
                    let m = _mm256_and_si256(bits, mant);
                    let bucket = _mm256_srli_epi32::<{ LevelIndex::SHIFT as i32 }>(m);
                    let lo = _mm256_i32gather_epi32::<4>(below.as_ptr().cast(), bucket);
                    let bd = _mm256_i32gather_epi32::<4>(boundary.as_ptr().cast(), bucket);
                    // m >= boundary (unsigned; boundary may be u32::MAX): !(boundary > m).
                    let flip = _mm256_set1_epi32(i32::MIN);
                    let gt =
                        _mm256_cmpgt_epi32(_mm256_xor_si256(bd, flip), _mm256_xor_si256(m, flip));
                    let inside = _mm256_andnot_si256(gt, _mm256_set1_epi32(1));
                    let l = _mm256_add_epi32(
                        _mm256_add_epi32(base, _mm256_mullo_epi32(exp, per_octave)),
                        _mm256_add_epi32(lo, inside),
                    );
                    let l = _mm256_min_epi32(_mm256_max_epi32(l, _mm256_setzero_si256()), top);
                    let tiny = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LT_OQ>(r, min_pos));
                    let l = _mm256_andnot_si256(tiny, l);
                    let out = _mm256_i32gather_epi32::<4>(stored.as_ptr().cast(), l);
                    let mut lanes = [0i32; 8];
                    _mm256_storeu_si256(lanes.as_mut_ptr().cast(), out);
                    for (&i, v) in chunk.iter().zip(&lanes) {
                        *gains.get_unchecked_mut(3 * i as usize + c as usize) = *v as u16;
                    }
                }
            }
        }
    }
}
