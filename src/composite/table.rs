//! The apply table: for each gain level and each of the 256 camera codes, the output code
//! `encode(decode(c)·g_l)`, computed once by the fixed-point power arithmetic of [`super::power`].

use super::kernel::{Lookup, LookupKernel};
use super::levels::{GAIN_ONE, MAX_GAIN, TOP_LEVEL, gain_of_level, quantize_gain};
use super::power;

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
    /// Per level, `K = round(2¹⁵·g_l^(1/2.4))` ([`super::power`]).
    scales: Vec<u16>,
    /// The same widened to 32 bits, for a vector gather ([`ApplyTable::scales_of`]).
    scales32: Vec<i32>,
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
            // `level` relies on it: no identity level outside that run (the rows change more
            // codes the further a gain is from 1).
            assert!(
                identity
                    .iter()
                    .enumerate()
                    .all(|(l, &id)| id == (a as usize..=b as usize).contains(&l)),
                "identity levels outside the run around 1"
            );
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
            Self {
                out,
                identity,
                unit: (lo, hi),
                scales32: scales.iter().map(|&k| i32::from(k)).collect(),
                scales,
                power,
            }
        })
    }

    /// The gains, `lo..=hi`, that [`ApplyTable::level`] stores as [`GAIN_ONE`] without quantizing.
    pub(super) fn unit(&self) -> (f32, f32) {
        self.unit
    }

    /// The level a gain is stored as: [`GAIN_ONE`] for a level that changes no code, else its
    /// [`quantize_gain`] level.
    ///
    /// The identity levels are exactly those of the gains `unit.0..=unit.1` (checked when the
    /// table is built), so a gain outside them keeps its level.
    #[inline]
    pub fn level(&self, g: f32) -> u16 {
        if g >= self.unit.0 && g <= self.unit.1 {
            GAIN_ONE
        } else {
            quantize_gain(g)
        }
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

    /// The `K` of level `l` (levels above [`TOP_LEVEL`] read as it): what a [`GainMap`](super::GainMap) stores
    /// beside each level for the power arithmetic.
    #[inline]
    pub fn scale(&self, l: u16) -> u16 {
        self.scales[usize::from(l.min(TOP_LEVEL))]
    }

    /// [`ApplyTable::scale`] of every level `0..=TOP_LEVEL`, widened to 32 bits (for a gather).
    pub(super) fn scales32(&self) -> &[i32] {
        &self.scales32
    }

    /// `out[i] = scale(levels[i])` for every `i`, with `kernel` (AVX2: eight levels a gather).
    ///
    /// # Panics
    /// If the slices' lengths differ.
    pub fn scales_of(&self, kernel: LookupKernel, levels: &[u16], out: &mut [u16]) {
        assert_eq!(levels.len(), out.len(), "levels and scales");
        let body = match kernel.0 {
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2(_) | Lookup::Avx2Power(_) => {
                let body = levels.len() - levels.len() % 8;
                // SAFETY: an `Avx2` kernel exists only after the CPU was found to have AVX2.
                unsafe { avx2_scales(&self.scales32, &levels[..body], &mut out[..body]) };
                body
            }
            Lookup::Portable => 0,
        };
        for (k, &l) in out[body..].iter_mut().zip(&levels[body..]) {
            *k = self.scale(l);
        }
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
            Lookup::Avx2(_) => {
                out.copy_from_slice(camera);
                // SAFETY: a `Lookup::Avx2` holds the `CpuChecked` token that only
                // `blend::kernel::Kernel::avx2` makes, after the CPU was found to have AVX2 (with
                // FMA and F16C); the slices have one length.
                unsafe { avx2::apply(&self.out, out, levels) }
            }
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2Power(_) => {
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
            Lookup::Avx2(_) => unsafe { avx2::apply(&self.out, bytes, levels) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as for `Avx2`.
            Lookup::Avx2Power(_) => unsafe {
                power::avx2::apply_in_place(self.power, bytes, scales)
            },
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

/// [`ApplyTable::scales_of`]'s vector body: eight levels widened, clamped to [`TOP_LEVEL`],
/// gathered from the widened table and packed back.
///
/// # Safety
/// The CPU must support AVX2; `levels` and `out` have the same length, a multiple of 8, and
/// `scales32` has `TOP_LEVEL + 1` entries.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2_scales(scales32: &[i32], levels: &[u16], out: &mut [u16]) {
    use std::arch::x86_64::*;
    assert!(levels.len() == out.len() && levels.len().is_multiple_of(8));
    assert_eq!(scales32.len(), usize::from(TOP_LEVEL) + 1);
    let top = _mm256_set1_epi32(i32::from(TOP_LEVEL));
    for (l, k) in levels.chunks_exact(8).zip(out.chunks_exact_mut(8)) {
        // SAFETY: eight u16s in each chunk (unaligned 16-byte load and store); every index is
        // clamped to TOP_LEVEL, inside the table (asserted above).
        unsafe {
            let wide = _mm256_cvtepu16_epi32(_mm_loadu_si128(l.as_ptr().cast()));
            let idx = _mm256_min_epi32(wide, top);
            let v = _mm256_i32gather_epi32::<4>(scales32.as_ptr(), idx);
            let packed = _mm256_packus_epi32(v, v);
            let packed = _mm256_permute4x64_epi64::<0b00_00_10_00>(packed);
            _mm_storeu_si128(k.as_mut_ptr().cast(), _mm256_castsi256_si128(packed));
        }
    }
}
