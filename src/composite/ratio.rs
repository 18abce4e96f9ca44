//! The gain map's levels of a run of pixels: each channel's ratio `1 − D/S`, guarded, and its
//! stored level (the apply table's, so a level that changes no code is stored as the level of 1),
//! with the composite's kernel.

use super::kernel::{Lookup, LookupKernel};
use super::shadow_ratio;
use super::table::ApplyTable;

/// `gains[3 slots[j] + c] = level(shadow_ratio(shadow[j][c], unshadowed[j][c]))` for every `j`,
/// and `scales[…]` its [`ApplyTable::scale`] at the same place: the gain map's levels of pixels
/// read in order and written where `slots` says, with `kernel` (AVX2: eight pixels at a time, the
/// ratio, its guard and the quantization in vector code, a group that changes no code stored at
/// once; bit for bit the portable one).
///
/// # Panics
/// If `shadow` or `unshadowed` is shorter than `slots`, `scales` is not as long as `gains`, or a
/// slot is outside `gains`.
pub fn ratio_levels(
    kernel: LookupKernel,
    (gains, scales): (&mut [u16], &mut [u16]),
    slots: &[u32],
    shadow: &[[f32; 3]],
    unshadowed: &[[f32; 3]],
) {
    // (A slot outside `gains` panics: the portable path indexes it, the vector one asserts.)
    assert!(shadow.len() >= slots.len() && unshadowed.len() >= slots.len());
    assert_eq!(gains.len(), scales.len(), "levels and scales");
    let table = ApplyTable::get();
    let portable = |gains: &mut [u16], scales: &mut [u16], from: usize| {
        for j in from..slots.len() {
            let (d, s, i) = (shadow[j], unshadowed[j], 3 * slots[j] as usize);
            for c in 0..3 {
                let l = table.level(shadow_ratio(d[c], s[c]));
                gains[i + c] = l;
                scales[i + c] = table.scale(l);
            }
        }
    };
    match kernel.0 {
        #[cfg(target_arch = "x86_64")]
        Lookup::Avx2(_) | Lookup::Avx2Power(_) => {
            let body = slots.len() - slots.len() % 8;
            // SAFETY: an `Avx2` kernel exists only after the CPU was found to have AVX2; the
            // sums are at least `body` long (asserted above), and `levels` checks the slots
            // against `gains` itself.
            unsafe {
                avx2_levels::levels(
                    (gains, scales),
                    &slots[..body],
                    (&shadow[..body], &unshadowed[..body]),
                    table,
                )
            };
            portable(gains, scales, body);
        }
        Lookup::Portable => portable(gains, scales, 0),
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2_levels {
    use super::super::levels::{GAIN_ONE, LEVELS_PER_OCTAVE, LevelIndex, MAX_GAIN, TOP_LEVEL};
    use super::super::table::ApplyTable;
    use crate::composite::MIN_UNSHADOWED;
    use std::arch::x86_64::*;

    /// [`super::ratio_levels`] on 8 pixels (24 channels, read as three contiguous vectors: no
    /// gathers) at a time: `r = clamp(1 − d/s, 0, MAX_GAIN)` where `s > MIN_UNSHADOWED` and both
    /// are finite, else 1, in vector code (the same IEEE operations as [`super::shadow_ratio`]);
    /// eight pixels whose every `r` lies in the table's unit range (its gains quantize to levels
    /// that change no code) are stored as [`GAIN_ONE`] at once, the others by [`quantize8`] and
    /// their scales by a gather of the widened table.
    ///
    /// # Safety
    /// The CPU must support AVX2; `slots.len()` is a multiple of 8 and at most the sums' length,
    /// `scales` is as long as `gains`, and every slot's three levels lie inside `gains`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn levels(
        (gains, scales): (&mut [u16], &mut [u16]),
        slots: &[u32],
        (shadow, unshadowed): (&[[f32; 3]], &[[f32; 3]]),
        table: &ApplyTable,
    ) {
        assert_eq!(slots.len() % 8, 0);
        assert!(shadow.len() >= slots.len() && unshadowed.len() >= slots.len());
        // The largest slot, not a test per slot: `max` compiles to vector code (a short-circuit
        // per slot was a sixth of this function's time at 1080p).
        let top = slots.iter().copied().max().unwrap_or(0);
        assert!(
            slots.is_empty() || 3 * top as usize + 2 < gains.len(),
            "slot outside the map"
        );
        assert_eq!(gains.len(), scales.len());
        let (dp, sp) = (
            shadow.as_ptr().cast::<f32>(),
            unshadowed.as_ptr().cast::<f32>(),
        );
        let one = _mm256_set1_ps(1.0);
        let zero = _mm256_setzero_ps();
        let inf = _mm256_set1_ps(f32::INFINITY);
        let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
        let min_s = _mm256_set1_ps(MIN_UNSHADOWED);
        let consts = Quantize::new(table);
        let (max_gain, (lo, hi)) = (consts.max_gain, consts.unit);
        for (b, chunk) in slots.chunks_exact(8).enumerate() {
            let mut r = [0.0f32; 24];
            let mut unit = true;
            for v in 0..3 {
                // SAFETY: 24 (b + 1) <= 3 · slots.len() <= 3 · the sums' length (asserted above),
                // so the 8 floats at 24 b + 8 v are inside both sums; unaligned loads.
                unsafe {
                    let d = _mm256_loadu_ps(dp.add(24 * b + 8 * v));
                    let s = _mm256_loadu_ps(sp.add(24 * b + 8 * v));
                    // Finite: |x| < ∞ (false for NaN).
                    let fin = |x| _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(x, abs), inf);
                    let usable = _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_GT_OQ>(s, min_s),
                        _mm256_and_ps(fin(s), fin(d)),
                    );
                    let q = _mm256_sub_ps(one, _mm256_div_ps(d, s));
                    // clamp(q, 0, MAX_GAIN) as `f32::clamp` (q is finite where it is used).
                    let q = _mm256_min_ps(_mm256_max_ps(q, zero), max_gain);
                    let rv = _mm256_blendv_ps(one, q, usable);
                    let inside = _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_GE_OQ>(rv, lo),
                        _mm256_cmp_ps::<_CMP_LE_OQ>(rv, hi),
                    );
                    unit &= _mm256_movemask_ps(inside) == 0xff;
                    _mm256_storeu_ps(r.as_mut_ptr().add(8 * v), rv);
                }
            }
            // The 24 levels and their scales, in the channel order of the map.
            let (mut l, mut k) = ([GAIN_ONE; 24], [table.scale(GAIN_ONE); 24]);
            if !unit {
                // SAFETY: AVX2 is enabled in this function; `r` holds 24 floats, `l` and `k` 24
                // u16s; every level is at most TOP_LEVEL, inside the widened table.
                unsafe {
                    let rp = r.as_ptr();
                    let q = |v: usize| quantize8(_mm256_loadu_ps(rp.add(8 * v)), &consts);
                    let (l0, l1, l2) = (q(0), q(1), q(2));
                    let scale = |l| _mm256_i32gather_epi32::<4>(consts.scales, l);
                    store24(&mut l, l0, l1, l2);
                    store24(&mut k, scale(l0), scale(l1), scale(l2));
                }
            }
            let first = chunk[0] as usize;
            // Consecutive: the eight slots equal `first + 0..8`, in one compare.
            // SAFETY: AVX2 is enabled here; `chunk` holds eight u32s (an unaligned load).
            let consecutive = unsafe {
                let v = _mm256_loadu_si256(chunk.as_ptr().cast());
                let iota = _mm256_add_epi32(
                    _mm256_set1_epi32(first as i32),
                    _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                );
                _mm256_movemask_epi8(_mm256_cmpeq_epi32(v, iota)) == -1
            };
            if consecutive {
                // SAFETY: every slot's three levels lie inside `gains` (and `scales`, as long),
                // and these eight slots are consecutive.
                unsafe {
                    gains
                        .get_unchecked_mut(3 * first..3 * first + 24)
                        .copy_from_slice(&l);
                    scales
                        .get_unchecked_mut(3 * first..3 * first + 24)
                        .copy_from_slice(&k);
                }
            } else {
                for (j, &i) in chunk.iter().enumerate() {
                    let at = 3 * i as usize;
                    // SAFETY: as above.
                    unsafe {
                        gains
                            .get_unchecked_mut(at..at + 3)
                            .copy_from_slice(&l[3 * j..3 * j + 3]);
                        scales
                            .get_unchecked_mut(at..at + 3)
                            .copy_from_slice(&k[3 * j..3 * j + 3]);
                    }
                }
            }
        }
    }

    /// Three vectors of eight 32-bit values (each below 2¹⁶) as 24 u16s, in order.
    #[target_feature(enable = "avx2")]
    fn store24(out: &mut [u16; 24], a: __m256i, b: __m256i, c: __m256i) {
        // packus interleaves the 128-bit lanes; the permutes put them back in order.
        let ab = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi32(a, b));
        let cc = _mm256_permute4x64_epi64::<0b00_00_10_00>(_mm256_packus_epi32(c, c));
        // SAFETY: 32 bytes at `out`, then 16 at `out + 16` (48 in all, the array's size).
        unsafe {
            _mm256_storeu_si256(out.as_mut_ptr().cast(), ab);
            _mm_storeu_si128(out.as_mut_ptr().add(16).cast(), _mm256_castsi256_si128(cc));
        }
    }

    /// The constants of [`quantize8`].
    pub struct Quantize {
        packed: *const i32,
        /// [`ApplyTable::scale`] of every level, widened (`TOP_LEVEL + 1` words).
        scales: *const i32,
        unit: (__m256, __m256),
        max_gain: __m256,
        min_positive: __m256,
    }

    impl Quantize {
        /// For `table`'s unit range.
        #[target_feature(enable = "avx2")]
        pub fn new(table: &ApplyTable) -> Self {
            let (lo, hi) = table.unit();
            Self {
                packed: LevelIndex::get().packed.as_ptr().cast(),
                scales: table.scales32().as_ptr(),
                unit: (_mm256_set1_ps(lo), _mm256_set1_ps(hi)),
                max_gain: _mm256_set1_ps(MAX_GAIN),
                min_positive: _mm256_set1_ps(f32::MIN_POSITIVE),
            }
        }
    }

    /// [`ApplyTable::level`] of eight gains at once, each in `[0, MAX_GAIN]` (not NaN): the unit
    /// range to [`GAIN_ONE`], below the smallest normal float to 0, else [`quantize_gain`](super::super::levels::quantize_gain)'s
    /// level — the octave from the exponent, the level within it from the mantissa's bucket in
    /// one gather of [`LevelIndex`]'s packed words (the boundaries below the bucket, and the one
    /// inside it, compared with the mantissa's low bits). Bit for bit the scalar functions
    /// (`quantize8_is_the_scalar_level`).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn quantize8(g: __m256, c: &Quantize) -> __m256i {
        let bits = _mm256_castps_si256(_mm256_min_ps(g, c.max_gain));
        let octave = _mm256_sub_epi32(_mm256_srli_epi32::<23>(bits), _mm256_set1_epi32(127));
        let m = _mm256_and_si256(bits, _mm256_set1_epi32(0x7f_ffff));
        let bucket = _mm256_srli_epi32::<{ LevelIndex::SHIFT as i32 }>(m);
        // SAFETY: `bucket` < 2¹², the packed table's length (one word per bucket).
        let entry = unsafe { _mm256_i32gather_epi32::<4>(c.packed, bucket) };
        let below = _mm256_srli_epi32::<12>(entry);
        let offset = _mm256_and_si256(entry, _mm256_set1_epi32(0xfff));
        let low = _mm256_and_si256(m, _mm256_set1_epi32((1 << LevelIndex::SHIFT) - 1));
        // within = below + (low ≥ offset): the compare is −1 where offset > low.
        let past = _mm256_andnot_si256(_mm256_cmpgt_epi32(offset, low), _mm256_set1_epi32(1));
        let level = _mm256_add_epi32(
            _mm256_add_epi32(
                _mm256_set1_epi32(i32::from(GAIN_ONE)),
                _mm256_mullo_epi32(octave, _mm256_set1_epi32(LEVELS_PER_OCTAVE as i32)),
            ),
            _mm256_add_epi32(below, past),
        );
        let level = _mm256_min_epi32(
            _mm256_max_epi32(level, _mm256_setzero_si256()),
            _mm256_set1_epi32(i32::from(TOP_LEVEL)),
        );
        let tiny = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LT_OQ>(g, c.min_positive));
        let level = _mm256_andnot_si256(tiny, level);
        let unit = _mm256_castps_si256(_mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GE_OQ>(g, c.unit.0),
            _mm256_cmp_ps::<_CMP_LE_OQ>(g, c.unit.1),
        ));
        _mm256_blendv_epi8(level, _mm256_set1_epi32(i32::from(GAIN_ONE)), unit)
    }

    #[cfg(test)]
    mod tests {
        use super::super::super::levels::quantize_gain;
        use super::*;

        #[test]
        fn quantize8_is_the_scalar_level() {
            if !is_x86_feature_detected!("avx2") {
                return;
            }
            let table = ApplyTable::get();
            let index = LevelIndex::get();
            // Every boundary of every octave ± 2 ulps, the unit range's ends, zero, the
            // smallest normals and subnormals, MAX_GAIN and a sweep of random gains.
            let mut gains = vec![0.0f32, f32::MIN_POSITIVE, 1e-39, 1e-45, MAX_GAIN, 1.0];
            let (lo, hi) = table.unit();
            for x in [lo, hi] {
                gains.extend([x, x.next_down(), x.next_up()]);
            }
            for octave in -14i32..2 {
                for (b, &x) in index.boundary.iter().enumerate() {
                    let m = if x == u32::MAX {
                        (b as u32) << LevelIndex::SHIFT
                    } else {
                        x
                    };
                    for dm in [-2i64, -1, 0, 1, 2] {
                        let mm = (i64::from(m) + dm).clamp(0, 0x7f_ffff) as u32;
                        let bits = (((octave + 127) as u32) << 23) | mm;
                        gains.push(f32::from_bits(bits));
                    }
                }
            }
            for k in 0..100_000u64 {
                let (a, b) = crate::rng::unit_pair(crate::rng::hash4(31, k, 0, 0));
                gains.push((a * 4.0 * 2f64.powf(-20.0 * b)) as f32);
            }
            gains.retain(|g| (0.0..=MAX_GAIN).contains(g));
            while gains.len() % 8 != 0 {
                gains.push(0.5);
            }
            // SAFETY: AVX2 was detected above.
            let c = unsafe { Quantize::new(table) };
            for chunk in gains.chunks_exact(8) {
                let mut out = [0i32; 8];
                // SAFETY: AVX2; `chunk` and `out` hold eight values.
                unsafe {
                    let l = quantize8(_mm256_loadu_ps(chunk.as_ptr()), &c);
                    _mm256_storeu_si256(out.as_mut_ptr().cast(), l);
                }
                for (&g, &l) in chunk.iter().zip(&out) {
                    assert_eq!(
                        l,
                        i32::from(table.level(g)),
                        "gain {g:e} ({:#x})",
                        g.to_bits()
                    );
                    if !(lo..=hi).contains(&g) {
                        assert_eq!(l, i32::from(quantize_gain(g)), "gain {g:e}");
                    }
                }
            }
        }
    }
}
