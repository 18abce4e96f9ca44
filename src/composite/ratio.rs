//! The gain map's levels of a run of pixels: each channel's ratio `1 − D/S`, guarded, and its
//! stored level (the apply table's, so a level that changes no code is stored as the level of 1),
//! with the composite's kernel.

use super::kernel::{Lookup, LookupKernel};
use super::levels::LevelIndex;
use super::shadow_ratio;
use super::table::ApplyTable;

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
        Lookup::Avx2(_) | Lookup::Avx2Power(_) => {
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

#[cfg(target_arch = "x86_64")]
mod avx2_levels {
    use super::super::levels::{GAIN_ONE, LEVELS_PER_OCTAVE, LevelIndex, MAX_GAIN, TOP_LEVEL};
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
