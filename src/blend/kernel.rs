//! The blend's inner kernel: `out[j]_c += Σ_g w[g]_c · x_g[j]` over all of a tile's dense f16 planes,
//! for the three colour channels, in one pass.
//!
//! The sum is register-blocked: [`BLOCK`] pixels are held as `3 × BLOCK` f32 accumulators for the
//! whole walk over the planes, so each plane value is loaded once, converted once and multiply-added
//! into registers, and the tile's output is touched once at the end. No accumulator goes through
//! memory between planes.
//!
//! One place decides which kernel runs: [`Kernel::detect`] probes the CPU once, [`Kernel::get`] returns
//! the cached choice, and every call goes through [`Kernel::add_f16`]. The portable kernel is plain
//! Rust (the oracle), summing in the same order; the AVX2 kernel converts 8 halves at a time with F16C
//! and multiply-adds with FMA, reading the planes in place.

use half::f16;
use std::sync::OnceLock;

/// Pixels summed in registers at once: 3 × 24 sums fill nine of AVX2's sixteen registers, leaving
/// three for the broadcast weights and one for a plane's values (at 32 pixels the compiler spilled
/// an accumulator, and its store-to-load chain took half the time).
pub const BLOCK: usize = 24;

/// Which implementation of the kernel runs.
///
/// Safe code can name [`Kernel::Portable`] but can only obtain [`Kernel::Avx2`] from
/// [`Kernel::detect`] or [`Kernel::avx2`], which check the CPU first: its [`CpuChecked`] token has a
/// private field, so the AVX2 instructions never run on a CPU without them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Plain Rust, any CPU.
    Portable,
    /// x86-64 with AVX2, FMA and F16C (confirmed when the token was made).
    Avx2(CpuChecked),
}

/// Proof that the CPU was probed and has AVX2, FMA and F16C; only this module can make one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuChecked(());

static KERNEL: OnceLock<Kernel> = OnceLock::new();

impl Kernel {
    /// Probe the CPU. `RELIGHT_KERNEL=portable` forces the portable kernel (for comparisons).
    pub fn detect() -> Self {
        if std::env::var("RELIGHT_KERNEL").is_ok_and(|v| v == "portable") {
            return Kernel::Portable;
        }
        Self::avx2().unwrap_or(Kernel::Portable)
    }

    /// The AVX2 kernel if this CPU has AVX2, FMA and F16C (whatever `RELIGHT_KERNEL` says).
    pub fn avx2() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("f16c")
        {
            return Some(Kernel::Avx2(CpuChecked(())));
        }
        None
    }

    /// The kernel chosen for this process (probed on first use).
    pub fn get() -> Self {
        *KERNEL.get_or_init(Self::detect)
    }

    /// `out[j][c] += Σ_g weights[g][c] · planes[g][j]`, the sum formed from zero in plane order and
    /// then added to `out[j]`.
    ///
    /// # Panics
    /// If `planes` and `weights` differ in length or any plane's length differs from `out`'s.
    pub fn add_f16(self, out: &mut [[f32; 3]], planes: &[&[f16]], weights: &[[f32; 3]]) {
        assert_eq!(planes.len(), weights.len(), "one weight per plane");
        assert!(
            planes.iter().all(|p| p.len() == out.len()),
            "every plane covers the tile"
        );
        if planes.is_empty() {
            return;
        }
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an `Avx2` value holds a `CpuChecked` token, which only `Kernel::avx2` makes,
            // after `is_x86_feature_detected!` confirmed AVX2, FMA and F16C; the assert above
            // guarantees that every plane holds exactly `out.len()` values, all the kernel reads.
            Kernel::Avx2(CpuChecked(())) => unsafe { avx2::add(out, planes, weights) },
            _ => portable(out, planes, weights),
        }
    }

    /// [`add_f16`](Self::add_f16) over the blocked values of one tile ([`super::blocked`]):
    /// `out[j][c] += Σ_g weights[g][c] · x_{slots[g]}[j]`, the sum formed in the same order (so the
    /// same bits as `add_f16` on the same planes). `None` from the portable kernel, which reads
    /// the bundle's own planes.
    ///
    /// # Panics
    /// If `slots` and `weights` differ in length, a slot is not below `tile_slots`, or `values`
    /// holds fewer than `⌈out.len() / BLOCK⌉ · tile_slots · BLOCK` values.
    pub fn add_blocked(
        self,
        out: &mut [[f32; 3]],
        values: &[f16],
        tile_slots: usize,
        slots: &[u32],
        weights: &[[f32; 3]],
    ) -> Option<()> {
        assert_eq!(slots.len(), weights.len(), "one weight per slot");
        assert!(
            slots.iter().all(|&k| (k as usize) < tile_slots),
            "a slot of the tile"
        );
        assert!(
            values.len() >= out.len().div_ceil(BLOCK) * tile_slots * BLOCK,
            "the tile's blocks"
        );
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as `add_f16`: the token proves AVX2, FMA and F16C; the asserts above bound
            // every read (block `b`, slot `k`: values `(b · tile_slots + k) · BLOCK ..` + BLOCK).
            Kernel::Avx2(CpuChecked(())) => {
                unsafe { avx2::add_blocked(out, values, tile_slots, slots, weights) };
                Some(())
            }
            _ => None,
        }
    }
}

/// The plain kernel: per block of [`BLOCK`] pixels, `acc = 0`, `acc += w_g · x_g` for each plane in
/// order, `out += acc`.
pub fn portable(out: &mut [[f32; 3]], planes: &[&[f16]], weights: &[[f32; 3]]) {
    let mut start = 0;
    while start < out.len() {
        let len = BLOCK.min(out.len() - start);
        let mut acc = [[0.0f32; 3]; BLOCK];
        for (plane, w) in planes.iter().zip(weights) {
            for (a, v) in acc[..len].iter_mut().zip(&plane[start..start + len]) {
                let x = v.to_f32();
                for c in 0..3 {
                    a[c] += w[c] * x;
                }
            }
        }
        for (o, a) in out[start..start + len].iter_mut().zip(&acc) {
            for c in 0..3 {
                o[c] += a[c];
            }
        }
        start += len;
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::BLOCK;
    use half::f16;
    use std::arch::x86_64::*;

    /// How far ahead of the block each plane is prefetched, in values: four 64-byte lines. A block
    /// walks every plane of the tile (tens to hundreds, a few kilobytes apart), so no hardware
    /// prefetcher follows the reads; one plane's line costs a few cycles of multiply-adds and a
    /// line from memory a few hundred, so each plane's lines are asked for about five blocks early
    /// (two lines ahead did as well within this machine's noise, none at all half as well).
    const AHEAD: usize = 128;

    /// Blocks of [`BLOCK`] pixels, then of 8, then the last `n % 8` pixels in scalar code; each
    /// block's `3 × BLOCK` sums in registers for the walk over every plane, then added to `out`.
    ///
    /// # Safety
    /// The CPU must support AVX2, FMA and F16C, and every plane must have the length of `out`.
    #[target_feature(enable = "avx2,fma,f16c")]
    pub unsafe fn add(out: &mut [[f32; 3]], planes: &[&[f16]], weights: &[[f32; 3]]) {
        let n = out.len();
        assert!(planes.iter().all(|p| p.len() == n) && planes.len() == weights.len());
        let mut j = 0;
        while j + BLOCK <= n {
            // SAFETY: j + BLOCK <= n, the length of every plane and of `out`.
            unsafe { block::<{ BLOCK / 8 }>(out, planes, weights, j) };
            j += BLOCK;
        }
        while j + 8 <= n {
            // SAFETY: j + 8 <= n.
            unsafe { block::<1>(out, planes, weights, j) };
            j += 8;
        }
        for (k, o) in out.iter_mut().enumerate().skip(j) {
            let mut acc = [0.0f32; 3];
            for (p, w) in planes.iter().zip(weights) {
                let x = p[k].to_f32();
                for c in 0..3 {
                    acc[c] = w[c].mul_add(x, acc[c]);
                }
            }
            for c in 0..3 {
                o[c] += acc[c];
            }
        }
    }

    /// How far ahead of each read the blocked walk prefetches, in bytes. The walk is one forward
    /// stream, which the hardware prefetcher follows too; in five alternated runs of the scale
    /// bench at 1080p, 4 KiB ahead read the tiles at a median 57 % of the read bandwidth against
    /// 54 % without (1, 2 and 8 KiB within the noise of 4).
    const BLOCKED_AHEAD: usize = 4096;

    /// Blocked values ([`super::super::blocked`]): per block of [`BLOCK`] pixels (the last one
    /// padded with zeros in `values`), its `3 × BLOCK` sums in registers over the slots in order,
    /// then the block's pixels of `out` added to; each read prefetches [`BLOCKED_AHEAD`] on.
    ///
    /// # Safety
    /// AVX2, FMA and F16C; every slot below `tile_slots`, and `values` at least
    /// `⌈out.len() / BLOCK⌉ · tile_slots · BLOCK` long.
    #[target_feature(enable = "avx2,fma,f16c")]
    pub unsafe fn add_blocked(
        out: &mut [[f32; 3]],
        values: &[f16],
        tile_slots: usize,
        slots: &[u32],
        weights: &[[f32; 3]],
    ) {
        const V: usize = BLOCK / 8;
        for (b, out) in out.chunks_mut(BLOCK).enumerate() {
            // SAFETY: block b's slots lie at (b · tile_slots + k) · BLOCK .. + BLOCK, inside
            // `values` (the caller's contract).
            let base = unsafe { values.as_ptr().add(b * tile_slots * BLOCK) };
            let mut acc = [[_mm256_setzero_ps(); V]; 3];
            for (&k, w) in slots.iter().zip(weights) {
                // SAFETY: as above; unaligned loads.
                unsafe {
                    let at = base.add(k as usize * BLOCK);
                    // A prefetch never faults (the address may lie past the tile).
                    _mm_prefetch::<_MM_HINT_T0>(at.cast::<i8>().wrapping_add(BLOCKED_AHEAD));
                    let src = at.cast::<__m128i>();
                    let wc = [
                        _mm256_set1_ps(w[0]),
                        _mm256_set1_ps(w[1]),
                        _mm256_set1_ps(w[2]),
                    ];
                    for v in 0..V {
                        let x = _mm256_cvtph_ps(_mm_loadu_si128(src.add(v)));
                        for (a, w) in acc.iter_mut().zip(&wc) {
                            a[v] = _mm256_fmadd_ps(*w, x, a[v]);
                        }
                    }
                }
            }
            let mut soa = [[[0.0f32; 8]; V]; 3];
            for c in 0..3 {
                for v in 0..V {
                    // SAFETY: `soa[c][v]` is 8 f32s; an unaligned store.
                    unsafe { _mm256_storeu_ps(soa[c][v].as_mut_ptr(), acc[c][v]) };
                }
            }
            for (k, o) in out.iter_mut().enumerate() {
                for c in 0..3 {
                    o[c] += soa[c][k / 8][k % 8];
                }
            }
        }
    }

    /// `out[j .. j + 8V] += Σ_g w_g · x_g[j .. j + 8V]` with `3V` accumulators in registers;
    /// prefetches each plane [`AHEAD`] values on.
    ///
    /// # Safety
    /// AVX2, FMA and F16C; `j + 8V` at most the length of `out` and of every plane.
    #[target_feature(enable = "avx2,fma,f16c")]
    #[inline]
    unsafe fn block<const V: usize>(
        out: &mut [[f32; 3]],
        planes: &[&[f16]],
        weights: &[[f32; 3]],
        j: usize,
    ) {
        let mut acc = [[_mm256_setzero_ps(); V]; 3];
        for (p, w) in planes.iter().zip(weights) {
            if j + AHEAD < p.len() {
                // SAFETY: the address is inside the plane (a prefetch never faults anyway).
                unsafe { _mm_prefetch::<_MM_HINT_T0>(p.as_ptr().add(j + AHEAD).cast::<i8>()) };
            }
            // SAFETY: j + 8V <= p.len() (the caller's contract), so the V loads of 8 halves stay
            // inside the plane. Unaligned loads throughout.
            unsafe {
                let src = p.as_ptr().add(j).cast::<__m128i>();
                let wc = [
                    _mm256_set1_ps(w[0]),
                    _mm256_set1_ps(w[1]),
                    _mm256_set1_ps(w[2]),
                ];
                for v in 0..V {
                    let x = _mm256_cvtph_ps(_mm_loadu_si128(src.add(v)));
                    for (a, w) in acc.iter_mut().zip(&wc) {
                        a[v] = _mm256_fmadd_ps(*w, x, a[v]);
                    }
                }
            }
        }
        let mut soa = [[[0.0f32; 8]; V]; 3];
        for c in 0..3 {
            for v in 0..V {
                // SAFETY: `soa[c][v]` is 8 f32s; an unaligned store.
                unsafe { _mm256_storeu_ps(soa[c][v].as_mut_ptr(), acc[c][v]) };
            }
        }
        for (k, o) in out[j..j + 8 * V].iter_mut().enumerate() {
            for c in 0..3 {
                o[c] += soa[c][k / 8][k % 8];
            }
        }
    }
}
