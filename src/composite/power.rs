//! The per-frame gain as integer arithmetic instead of a table lookup: above the sRGB toe,
//! scaling linear light by `g` is an affine map of the 8-bit code.
//!
//! With `decode(c) = ((c/255 + 0.055)/1.055)^2.4` and `encode(x) = 1.055·x^(1/2.4) − 0.055`,
//!
//! ```text
//! 255·encode(decode(c)·g) = P(c)·k − 14.025,   k = g^(1/2.4),
//! P(c) = 255·1.055·decode(c)^(1/2.4) = c + 14.025             (c ≥ 11, above the input toe)
//! ```
//!
//! exact wherever the output is above the toe (`decode(c)·g > 0.0031308`, codes ≥ 10.3). Below
//! the input toe (`c ≤ 10`, `decode(c) = c/(255·12.92)`) `P(c)` is the same expression, a table of
//! 11 entries. So a channel is one multiply by a per-channel constant `k` that the gain map
//! computes at lighting rate — no table indexed by (level, code), no gather.
//!
//! **Fixed point.** `A(c) = round(128·P(c))` (≤ 34435) and `K = round(2¹⁵·k)` (≤ 58386 at the
//! largest gain, 4^(1/2.4) = 1.78) are `u16`; `y = ⌊A·K / 2¹⁶⌋ ≈ 64·P(c)·k` is one `mulhi` of 16
//! lanes, and the code is `(y − 865) >> 6`, i.e. `round(y/64 − 14.025)` (`865 ≈ 64·14.025 − 32`).
//!
//! **The output toe.** Below `y = 64·11 + 865` (output codes under 11) the encoder is not the
//! power law; but there `y` alone still fixes the output, `255·encode(((y + ½)/64 / 269.025)^2.4)`,
//! so the code is the number of thresholds ([`PowerTables::toe`]) at or below `y`: eleven comparisons, still no
//! table indexed by (level, code).
//!
//! **Error.** Under 0.03 of a code against the real-valued `255·encode(decode(c)·g)` (`A`'s and
//! `K`'s rounding and the truncation, each below 1/64 of the code-sized unit of `y`), so a result
//! is the exact encoder's code or, within 0.03 of a half, its neighbour (0.45 % of the table's
//! entries). [`ApplyTable`](super::ApplyTable)'s rows are *defined* by this arithmetic, so the
//! table lookup, this kernel and the GPU agree bit for bit.

/// `K` of a gain: `round(2¹⁵·g^(1/2.4))`, for `g` in `[0, MAX_GAIN]`.
pub fn scale_of_gain(g: f32) -> u16 {
    (f64::from(g.max(0.0)).powf(1.0 / 2.4) * 32768.0).round() as u16
}

/// The first code above the input toe (`11/255 > 0.04045`), where `P(c) = c + 14.025`.
pub const FIRST_LINEAR_CODE: u8 = 11;

/// `y` below this is an output code below 11: the output toe.
pub const TOE_Y: u16 = 64 * 11 + OFFSET;

/// `A(c) − 128·c` above the input toe: `round(128·14.025)`.
const BIAS: u16 = 1795;

/// `64·14.025 − 32`, rounded: `(y − OFFSET) >> 6` rounds `y/64 − 14.025` to the nearest code.
const OFFSET: u16 = 865;

/// Output codes counted in the toe (`1..=TOE_CODES`; a threshold at or above [`TOE_Y`] never
/// counts).
const TOE_CODES: usize = 11;

/// The arithmetic's constants, computed once.
#[derive(Debug)]
pub struct PowerTables {
    /// `A(c) = round(128·P(c))` for every code (module docs).
    pub factors: [u16; 256],
    /// `toe[k − 1]`: the smallest `y` whose toe output is at least code `k`, `k = 1..=11`, from
    /// `255·encode(((y + ½)/64 / 269.025)^2.4) ≥ k − ½` (the exact encoder, both of its segments).
    pub toe: [u16; TOE_CODES],
    /// The input toe's factors (codes `0..=10`) as low and high bytes of 16-entry shuffles.
    shuffle: ([u8; 16], [u8; 16]),
}

impl PowerTables {
    /// The tables (built once).
    pub fn get() -> &'static Self {
        static T: std::sync::OnceLock<PowerTables> = std::sync::OnceLock::new();
        T.get_or_init(|| {
            let mut factors = [0u16; 256];
            for (c, v) in factors.iter_mut().enumerate() {
                let lin = f64::from(crate::color::srgb_to_linear(c as f32 / 255.0));
                let p = if c >= usize::from(FIRST_LINEAR_CODE) {
                    c as f64 + 14.025
                } else {
                    255.0 * 1.055 * lin.powf(1.0 / 2.4)
                };
                *v = (128.0 * p).round() as u16;
            }
            let out = |y: u16| {
                let x = ((f64::from(y) + 0.5) / 64.0 / (255.0 * 1.055)).powf(2.4);
                255.0 * f64::from(crate::color::linear_to_srgb(x as f32))
            };
            let mut toe = [TOE_Y; TOE_CODES];
            for (k, v) in toe.iter_mut().enumerate() {
                if let Some(y) = (0..TOE_Y).find(|&y| out(y) >= k as f64 + 0.5) {
                    *v = y;
                }
            }
            let (mut lo, mut hi) = ([0u8; 16], [0u8; 16]);
            for c in 0..usize::from(FIRST_LINEAR_CODE) {
                lo[c] = factors[c] as u8;
                hi[c] = (factors[c] >> 8) as u8;
            }
            Self {
                factors,
                toe,
                shuffle: (lo, hi),
            }
        })
    }

    /// The output code of camera code `c` at scale `k` (module docs).
    #[inline]
    pub fn code(&self, c: u8, k: u16) -> u8 {
        let y = ((u32::from(self.factors[usize::from(c)]) * u32::from(k)) >> 16) as u16;
        if y >= TOE_Y {
            ((y - OFFSET) >> 6).min(255) as u8
        } else {
            self.toe.iter().filter(|&&t| y >= t).count() as u8
        }
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2 {
    use super::{BIAS, FIRST_LINEAR_CODE, OFFSET, PowerTables, TOE_Y};
    use std::arch::x86_64::*;

    /// `out[i] = t.code(camera[i], scales[i])`, 16 channels at a time ([`groups`]).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    ///
    /// # Panics
    /// If the slices' lengths differ.
    #[target_feature(enable = "avx2")]
    pub unsafe fn apply(t: &PowerTables, camera: &[u8], out: &mut [u8], scales: &[u16]) {
        let n = camera.len();
        assert!(out.len() == n && scales.len() == n);
        // SAFETY: three slices of `n` elements; AVX2 is the caller's.
        unsafe { groups(t, camera.as_ptr(), out.as_mut_ptr(), scales.as_ptr(), n) }
    }

    /// `bytes[i] = t.code(bytes[i], scales[i])` in place.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    ///
    /// # Panics
    /// If the slices' lengths differ.
    #[target_feature(enable = "avx2")]
    pub unsafe fn apply_in_place(t: &PowerTables, bytes: &mut [u8], scales: &[u16]) {
        let n = bytes.len();
        assert_eq!(scales.len(), n);
        let p = bytes.as_mut_ptr();
        // SAFETY: as for `apply`; `groups` reads each group's bytes before it writes them.
        unsafe { groups(t, p, p, scales.as_ptr(), n) }
    }

    /// `n` channels from `camera` to `out` (which may be `camera` itself: a group's bytes are
    /// read before they are written, and groups do not overlap), 32 and then 16 at a time; the
    /// last `n % 16` through a padded group of 16 on the stack.
    ///
    /// # Safety
    /// The CPU must support AVX2; `n` bytes at `camera` and `out` and `n` `u16` at `scales`.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn groups(
        t: &PowerTables,
        camera: *const u8,
        out: *mut u8,
        scales: *const u16,
        n: usize,
    ) {
        let mut j = 0;
        // SAFETY: every group lies inside the `n` elements; the tail's copies are `n − j` < 16
        // elements inside them and inside the arrays.
        unsafe {
            while j + 32 <= n {
                let a = codes(t, camera.add(j), scales.add(j));
                let b = codes(t, camera.add(j + 16), scales.add(j + 16));
                // 2 × 16 u16 → 32 u8 (saturating at 255): the pack interleaves 64-bit quarters
                // (a₀ b₀ a₁ b₁), the permutation puts them back in order.
                let p = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi16(a, b));
                _mm256_storeu_si256(out.add(j).cast(), p);
                j += 32;
            }
            if j + 16 <= n {
                store16(out.add(j), codes(t, camera.add(j), scales.add(j)));
                j += 16;
            }
            let rest = n - j;
            if rest > 0 {
                let (mut c, mut k) = ([0u8; 16], [0u16; 16]);
                std::ptr::copy_nonoverlapping(camera.add(j), c.as_mut_ptr(), rest);
                std::ptr::copy_nonoverlapping(scales.add(j), k.as_mut_ptr(), rest);
                let cp = c.as_mut_ptr();
                store16(cp, codes(t, cp, k.as_ptr()));
                std::ptr::copy_nonoverlapping(c.as_ptr(), out.add(j), rest);
            }
        }
    }

    /// 16 codes as `u16` lanes stored as 16 bytes (saturating at 255).
    ///
    /// # Safety
    /// The CPU must support AVX2; 16 bytes at `out`.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn store16(out: *mut u8, code: __m256i) {
        let p = _mm256_permute4x64_epi64::<0b00_00_10_00>(_mm256_packus_epi16(code, code));
        // SAFETY: the caller's.
        unsafe { _mm_storeu_si128(out.cast(), _mm256_castsi256_si128(p)) };
    }

    /// The codes of 16 channels as `u16` lanes: the affine formula, or where a lane is in
    /// either toe (dark camera codes, deep shadows: seldom in camera frames, so one branch
    /// guards both) [`codes_in_toe`].
    ///
    /// # Safety
    /// The CPU must support AVX2; 16 bytes at `camera` and 16 `u16` at `scales`.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn codes(t: &PowerTables, camera: *const u8, scales: *const u16) -> __m256i {
        // SAFETY: the caller's.
        unsafe {
            let c8 = _mm_loadu_si128(camera.cast());
            let k = _mm256_loadu_si256(scales.cast());
            let c = _mm256_cvtepu8_epi16(c8);
            // A(c) = 128·c + 1795 above the input toe; y is zeroed below it, so that the one
            // test of the output toe sends such a group to the toe's path too.
            let bias = _mm256_set1_epi16(BIAS as i16);
            let linear = _mm256_cmpgt_epi16(c, _mm256_set1_epi16(i16::from(FIRST_LINEAR_CODE) - 1));
            let f = _mm256_add_epi16(_mm256_slli_epi16::<7>(c), bias);
            let y = _mm256_and_si256(_mm256_mulhi_epu16(f, k), linear);
            // y ≤ 30678 < 2¹⁵: the signed comparison is the unsigned one.
            let toe = _mm256_cmpgt_epi16(_mm256_set1_epi16(TOE_Y as i16), y);
            if _mm256_movemask_epi8(toe) != 0 {
                return codes_in_toe(t, c8, k);
            }
            _mm256_srli_epi16::<6>(_mm256_sub_epi16(y, _mm256_set1_epi16(OFFSET as i16)))
        }
    }

    /// [`codes`] for a group with a lane in a toe: `A(c)` from the shuffle table below the
    /// input toe, and below the output toe the count of thresholds under `y`.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[inline(never)]
    #[target_feature(enable = "avx2")]
    unsafe fn codes_in_toe(t: &PowerTables, c8: __m128i, k: __m256i) -> __m256i {
        // SAFETY: AVX2 is the caller's; the loads read the tables' 16-byte arrays.
        unsafe {
            let c = _mm256_cvtepu8_epi16(c8);
            let f = _mm256_add_epi16(_mm256_slli_epi16::<7>(c), _mm256_set1_epi16(BIAS as i16));
            let low = _mm256_cmpgt_epi16(_mm256_set1_epi16(i16::from(FIRST_LINEAR_CODE)), c);
            let (lo, hi) = &t.shuffle;
            let idx = _mm_min_epu8(c8, _mm_set1_epi8(15));
            let s = _mm256_or_si256(
                _mm256_cvtepu8_epi16(_mm_shuffle_epi8(_mm_loadu_si128(lo.as_ptr().cast()), idx)),
                _mm256_slli_epi16::<8>(_mm256_cvtepu8_epi16(_mm_shuffle_epi8(
                    _mm_loadu_si128(hi.as_ptr().cast()),
                    idx,
                ))),
            );
            let y = _mm256_mulhi_epu16(_mm256_blendv_epi8(f, s, low), k);
            // Below TOE_Y the subtraction saturates at 0 and the count replaces it.
            let code =
                _mm256_srli_epi16::<6>(_mm256_subs_epu16(y, _mm256_set1_epi16(OFFSET as i16)));
            let mut count = _mm256_setzero_si256();
            for &th in &t.toe {
                // y > th − 1 is −1: subtracting it counts the threshold.
                count = _mm256_sub_epi16(
                    count,
                    _mm256_cmpgt_epi16(y, _mm256_set1_epi16(th as i16 - 1)),
                );
            }
            let in_toe = _mm256_cmpgt_epi16(_mm256_set1_epi16(TOE_Y as i16), y);
            _mm256_blendv_epi8(code, count, in_toe)
        }
    }
}
