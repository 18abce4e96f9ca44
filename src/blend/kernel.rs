//! The blend's inner kernel: `acc_c[j] += Σ_g w[g]_c · x_g[j]` over up to [`GROUP`] f16 planes, for the
//! three colour channels of a tile's accumulators.
//!
//! One place decides which kernel runs: [`Kernel::detect`] probes the CPU once, [`Kernel::get`] returns
//! the cached choice, and every call goes through [`Kernel::accumulate_f16`]. The portable kernel is
//! plain Rust (the oracle); the AVX2 kernel converts 8 halves at a time with F16C and multiply-adds
//! with FMA, reading the planes in place.

use half::f16;
use std::sync::OnceLock;

/// Planes added per call.
pub const GROUP: usize = 8;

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

    /// `acc[c][j] += Σ_{g < planes.len()} weights[g][c] · planes[g][j]`.
    ///
    /// # Panics
    /// If more than [`GROUP`] planes are given or any plane's length differs from the accumulators'.
    pub fn accumulate_f16(self, acc: &mut [Vec<f32>; 3], planes: &[&[f16]], weights: &[[f32; 3]]) {
        let n = acc[0].len();
        assert!(planes.len() <= GROUP && planes.len() == weights.len());
        assert!(acc.iter().all(|a| a.len() == n) && planes.iter().all(|p| p.len() == n));
        if planes.is_empty() {
            return;
        }
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2(CpuChecked(())) => {
                // Fewer than GROUP planes: repeat the first with zero weight (same cost, still vector).
                let p: [&[f16]; GROUP] =
                    std::array::from_fn(|g| planes.get(g).copied().unwrap_or(planes[0]));
                let w: [[f32; 3]; GROUP] =
                    std::array::from_fn(|g| weights.get(g).copied().unwrap_or([0.0; 3]));
                let [a0, a1, a2] = acc;
                // SAFETY: an `Avx2` value holds a `CpuChecked` token, which only `Kernel::avx2` makes,
                // after `is_x86_feature_detected!` confirmed AVX2, FMA and F16C; the asserts above guarantee that every slice holds exactly `n` values, which
                // is all the kernel reads and writes.
                unsafe { avx2::accumulate(a0, a1, a2, &p, &w) }
            }
            _ => portable(acc, planes, weights),
        }
    }
}

/// The plain kernel.
pub fn portable(acc: &mut [Vec<f32>; 3], planes: &[&[f16]], weights: &[[f32; 3]]) {
    for (g, plane) in planes.iter().enumerate() {
        for (c, a) in acc.iter_mut().enumerate() {
            let w = weights[g][c];
            for (x, v) in a.iter_mut().zip(plane.iter()) {
                *x += w * v.to_f32();
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::GROUP;
    use half::f16;
    use std::arch::x86_64::*;

    /// [`GROUP`] planes at once, 8 pixels per step; the last `n % 8` pixels in scalar code.
    ///
    /// # Safety
    /// The CPU must support AVX2, FMA and F16C, and every slice must have the length of `a0`.
    #[target_feature(enable = "avx2,fma,f16c")]
    pub unsafe fn accumulate(
        a0: &mut [f32],
        a1: &mut [f32],
        a2: &mut [f32],
        planes: &[&[f16]],
        weights: &[[f32; 3]],
    ) {
        let n = a0.len();
        assert!(planes.len() == GROUP && a1.len() == n && a2.len() == n);
        assert!(planes.iter().all(|p| p.len() == n));
        let w = |c: usize| -> [__m256; GROUP] {
            std::array::from_fn(|g| _mm256_set1_ps(weights[g][c]))
        };
        let (w0, w1, w2) = (w(0), w(1), w(2));
        let body = n - n % 8;
        let mut j = 0;
        while j < body {
            // SAFETY: j + 8 <= body <= n, so every load and store below stays inside its slice of
            // length n; unaligned loads and stores are used throughout.
            unsafe {
                let x: [__m256; GROUP] = std::array::from_fn(|g| {
                    _mm256_cvtph_ps(_mm_loadu_si128(planes[g].as_ptr().add(j).cast::<__m128i>()))
                });
                for (acc, wc) in [
                    (a0.as_mut_ptr(), &w0),
                    (a1.as_mut_ptr(), &w1),
                    (a2.as_mut_ptr(), &w2),
                ] {
                    let mut s = _mm256_loadu_ps(acc.add(j));
                    for g in 0..GROUP {
                        s = _mm256_fmadd_ps(wc[g], x[g], s);
                    }
                    _mm256_storeu_ps(acc.add(j), s);
                }
            }
            j += 8;
        }
        for k in body..n {
            for (c, acc) in [&mut *a0, &mut *a1, &mut *a2].into_iter().enumerate() {
                for g in 0..GROUP {
                    acc[k] += weights[g][c] * planes[g][k].to_f32();
                }
            }
        }
    }
}
