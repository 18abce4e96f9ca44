//! The gain map's levels of a run of pixels: each channel's ratio `1 − D/S`, guarded, and its
//! stored level (the apply table's, so a level that changes no code is stored as the level of 1),
//! with the composite's kernel.

use super::kernel::{Lookup, LookupKernel};
use super::shadow_ratio;
use super::table::ApplyTable;

/// `gains[3 slots[j] + c] = level(shadow_ratio(shadow[j][c], unshadowed[j][c]))` for every `j`:
/// the gain map's levels of pixels read in order and written where `slots` says, with `kernel`
/// (AVX2: eight pixels at a time, the ratio and its guard in vector code, the quantization per
/// channel only where some gain changes a code; bit for bit the portable one).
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
            // SAFETY: an `Avx2` kernel exists only after the CPU was found to have AVX2; the
            // slots were checked against `gains` above and the sums are at least `body` long.
            unsafe {
                avx2_levels::levels(
                    gains,
                    &slots[..body],
                    (&shadow[..body], &unshadowed[..body]),
                    table,
                )
            };
            portable(gains, body);
        }
        Lookup::Portable => portable(gains, 0),
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2_levels {
    use super::super::levels::{GAIN_ONE, MAX_GAIN};
    use super::super::table::ApplyTable;
    use crate::composite::MIN_UNSHADOWED;
    use std::arch::x86_64::*;

    /// [`super::ratio_levels`] on 8 pixels (24 channels, read as three contiguous vectors: no
    /// gathers) at a time: `r = clamp(1 − d/s, 0, MAX_GAIN)` where `s > MIN_UNSHADOWED` and both
    /// are finite, else 1, in vector code (the same IEEE operations as [`super::shadow_ratio`]);
    /// eight pixels whose every `r` lies in the table's unit range (its gains quantize to levels
    /// that change no code) are stored as [`GAIN_ONE`] at once, the others channel by channel by
    /// [`ApplyTable::level`].
    ///
    /// # Safety
    /// The CPU must support AVX2; `slots.len()` is a multiple of 8 and at most the sums' length,
    /// and every slot's three levels lie inside `gains`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn levels(
        gains: &mut [u16],
        slots: &[u32],
        (shadow, unshadowed): (&[[f32; 3]], &[[f32; 3]]),
        table: &ApplyTable,
    ) {
        assert_eq!(slots.len() % 8, 0);
        assert!(shadow.len() >= slots.len() && unshadowed.len() >= slots.len());
        assert!(slots.iter().all(|&i| 3 * i as usize + 2 < gains.len()));
        let (dp, sp) = (
            shadow.as_ptr().cast::<f32>(),
            unshadowed.as_ptr().cast::<f32>(),
        );
        let one = _mm256_set1_ps(1.0);
        let zero = _mm256_setzero_ps();
        let inf = _mm256_set1_ps(f32::INFINITY);
        let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
        let min_s = _mm256_set1_ps(MIN_UNSHADOWED);
        let max_gain = _mm256_set1_ps(MAX_GAIN);
        let (lo, hi) = table.unit();
        let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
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
            for (k, &i) in chunk.iter().enumerate() {
                let at = 3 * i as usize;
                // SAFETY: every slot's three levels lie inside `gains` (asserted above).
                let g = unsafe { gains.get_unchecked_mut(at..at + 3) };
                if unit {
                    g.copy_from_slice(&[GAIN_ONE; 3]);
                } else {
                    for c in 0..3 {
                        g[c] = table.level(r[3 * k + c]);
                    }
                }
            }
        }
    }
}
