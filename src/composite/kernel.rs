//! Which implementation runs the composite's per-frame lookups and the gain map's levels, chosen
//! by the same probe of the CPU as the blend's kernel ([`crate::blend::kernel::Kernel`]): one
//! scheme for every CPU kernel of relight.

use crate::blend::kernel::{CpuChecked, Kernel};

/// Which implementation runs the per-frame lookups `T[l][c]`: the power arithmetic on 16 lanes
/// with gathers for groups in the output toe (`avx2-power`, [`super::power`]), gathers of 8 alone
/// (`avx2`), or one lookup at a time (`portable`). (16-lane AVX-512 gathers measured no faster
/// than AVX2's, 0.19 against 0.20 ns a channel on a Xeon with both: the gather unit is the limit,
/// not the lanes; the arithmetic needs none.) The vector ones hold the token only the blend's
/// [`Kernel::avx2`] makes, after probing the CPU, so their instructions never run where they do
/// not exist. `RELIGHT_KERNEL=portable` forces the portable kernel, for the blend and here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LookupKernel(pub(super) Lookup);

/// The implementations; the vector ones hold the blend kernel's proof that the CPU was probed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Lookup {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2(CpuChecked),
    #[cfg(target_arch = "x86_64")]
    Avx2Power(CpuChecked),
}

impl LookupKernel {
    /// Every kernel this CPU can run, the portable one first and the fastest last: the vector ones
    /// where [`Kernel::avx2`] finds AVX2 (with the FMA and F16C the blend needs too).
    pub fn available() -> Vec<LookupKernel> {
        #[allow(unused_mut)]
        let mut all = vec![LookupKernel(Lookup::Portable)];
        #[cfg(target_arch = "x86_64")]
        if let Some(Kernel::Avx2(token)) = Kernel::avx2() {
            all.push(LookupKernel(Lookup::Avx2(token)));
            all.push(LookupKernel(Lookup::Avx2Power(token)));
        }
        all
    }

    /// The kernel of this process, as the blend's [`Kernel::get`] chose: the portable one with the
    /// portable blend (`RELIGHT_KERNEL=portable`), else the fastest.
    pub fn get() -> LookupKernel {
        match Kernel::get() {
            Kernel::Portable => LookupKernel(Lookup::Portable),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2(token) => LookupKernel(Lookup::Avx2Power(token)),
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Avx2(_) => LookupKernel(Lookup::Portable),
        }
    }

    /// Its name: `portable`, `avx2` (gathers) or `avx2-power`.
    pub fn name(self) -> &'static str {
        match self.0 {
            Lookup::Portable => "portable",
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2(_) => "avx2",
            #[cfg(target_arch = "x86_64")]
            Lookup::Avx2Power(_) => "avx2-power",
        }
    }
}
