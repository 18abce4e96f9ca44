//! Sensor effects: exposure, photon-like noise, 8-bit quantization with saturation, sRGB encoding.

use crate::blend::kernel::Kernel;
use crate::rng::{gaussian, hash4};
use crate::scene::linear_to_srgb;

/// A simple camera sensor model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Linear value that maps to full scale (255).
    pub white: f32,
    /// Noise standard deviation at full scale, as a fraction (shot-like: it scales with √value).
    pub noise: f32,
    /// Seed of the noise (a frame index, say).
    pub seed: u64,
}

/// Expose linear RGB to 8-bit sRGB: `v/white`, plus noise `σ·√(v/white)`, clamped (saturation),
/// encoded and rounded. Deterministic for a seed.
pub fn expose_to_srgb8(linear: &[f32], sensor: &Sensor) -> Vec<u8> {
    linear
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let x = (v / sensor.white).max(0.0);
            let noisy = x + sensor.noise
                * x.sqrt()
                * gaussian(hash4(sensor.seed, i as u64, 0x5e, 0)) as f32;
            (linear_to_srgb(noisy) * 255.0 + 0.5) as u8
        })
        .collect()
}

/// Exposure ratios of the bracketed probe: 16× apart, 2²⁰ overall. The sun is ~10⁵ times the sky,
/// and a probe pixel the disk fills sits ~2·10⁵ above the camera's white: at 2¹⁶ it still clipped
/// and the merged probe lost 13 % of the sun's energy (measured on `sunny:40:60`).
pub const BRACKET: [f32; 6] = [
    1.0,
    1.0 / 16.0,
    1.0 / 256.0,
    1.0 / 4096.0,
    1.0 / 65536.0,
    1.0 / 1_048_576.0,
];

/// An HDR probe frame as a real rig makes one (the paper's §2.1): the scene shot at the
/// [`BRACKET`] exposures, each through [`expose_to_srgb8`] (noise, 8-bit quantization, saturation),
/// then merged — each pixel from the longest exposure that is not saturated, linearized and scaled
/// back by its exposure. `white` is the longest exposure's full scale.
pub fn bracketed_hdr(linear: &[f32], white: f32, noise: f32, seed: u64) -> Vec<f32> {
    const SATURATED: u8 = 250;
    let lut = crate::color::srgb8_to_linear_table();
    let shots: Vec<Vec<u8>> = BRACKET
        .iter()
        .enumerate()
        .map(|(k, e)| {
            expose_to_srgb8(
                linear,
                &Sensor {
                    white: white / e,
                    noise,
                    seed: seed.wrapping_mul(31).wrapping_add(k as u64),
                },
            )
        })
        .collect();
    (0..linear.len() / 3)
        .flat_map(|p| {
            let i = 3 * p;
            let k = (0..BRACKET.len())
                .find(|&k| shots[k][i..i + 3].iter().all(|&b| b < SATURATED))
                .unwrap_or(BRACKET.len() - 1);
            let scale = white / BRACKET[k];
            [0, 1, 2].map(|c| lut[shots[k][i + c] as usize] * scale)
        })
        .collect()
}

/// Shot noise of the synthetic sources' sensor: its standard deviation at full scale, a fraction
/// of it (it grows as `√x`). A webcam's is about this: 1.1–1.3 codes of 255 at mid-grey and white.
pub const PHOTON_NOISE: f32 = 0.01;

/// Read noise of the synthetic sources' sensor, a fraction of full scale: 1.6 codes at black
/// (where the sRGB slope is steepest).
pub const READ_NOISE: f32 = 0.0005;

/// Entries of the table of standard normal samples a frame's noise is read from (contiguously,
/// from an offset drawn per frame).
const NOISE_TABLE: usize = 1 << 20;

/// Per-frame sensor noise for the synthetic camera and probe (`[run.camera] noise`,
/// `[run.probe] noise`): at `level` 1, a value `x` (a fraction of its exposure's full scale)
/// becomes `x + σ(x)·z`, `σ(x) = level·√(PHOTON_NOISE²·x + READ_NOISE²)`, `z` standard normal and
/// new every frame, then quantized to 8 bits as the sensor's output is. Seeded per frame (the
/// frame's sequence number): a replay of a run draws the same noise.
///
/// Speed: the `z` are read from one table of 2²⁰ samples, contiguously from an offset hashed from
/// the seed, so a pixel's noise differs from frame to frame while a frame costs a pass over its
/// bytes (the pattern repeats every 2²⁰ channels within a frame, beyond 640×480).
#[derive(Debug, Clone)]
pub struct FrameNoise {
    level: f32,
    /// The noise's standard deviation in 8-bit sRGB codes at each camera code.
    code_sigma: [f32; 256],
    z: Vec<f32>,
    encoder: crate::color::Srgb8Encoder,
    decode: [f32; 256],
}

impl FrameNoise {
    /// Noise at `level` times the stated sensor's (0: none).
    pub fn new(level: f32) -> Self {
        let decode = crate::color::srgb8_to_linear_table();
        let mut code_sigma = [0.0; 256];
        for (c, s) in code_sigma.iter_mut().enumerate() {
            let x = decode[c];
            // d(255·encode)/dx: linear below the toe, the power law above it.
            let slope = if x <= 0.003_130_8 {
                255.0 * 12.92
            } else {
                255.0 * 1.055 / 2.4 * x.powf(1.0 / 2.4 - 1.0)
            };
            *s = Self::sigma_at(level, x) * slope;
        }
        let z = (0..NOISE_TABLE as u64)
            .map(|i| gaussian(hash4(0x5e_4502, i, 0, 0)) as f32)
            .collect();
        Self {
            level,
            code_sigma,
            z,
            encoder: crate::color::Srgb8Encoder::default(),
            decode,
        }
    }

    fn sigma_at(level: f32, x: f32) -> f32 {
        level * (PHOTON_NOISE * PHOTON_NOISE * x.max(0.0) + READ_NOISE * READ_NOISE).sqrt()
    }

    /// `σ(x)` at a fraction `x` of full scale.
    pub fn sigma(&self, x: f32) -> f32 {
        Self::sigma_at(self.level, x)
    }

    /// The noise's standard deviation in codes at camera code `c` (before quantization).
    pub fn code_sigma(&self, c: u8) -> f32 {
        self.code_sigma[usize::from(c)]
    }

    /// The frame's `z`, from the table at an offset drawn from `seed`: `f(i, z_i)` for each `i`.
    fn for_each(&self, n: usize, seed: u64, mut f: impl FnMut(usize, f32)) {
        let mut at = (hash4(seed, 0x0ff5e7, 0, 0) as usize) % NOISE_TABLE;
        let mut i = 0;
        while i < n {
            let run = (NOISE_TABLE - at).min(n - i);
            for (k, &z) in self.z[at..at + run].iter().enumerate() {
                f(i + k, z);
            }
            i += run;
            at = 0;
        }
    }

    /// An 8-bit sRGB frame (the synthetic camera's) with this frame's noise, in place:
    /// `c ← round(c + σ_code(c)·z)`, clamped to `0..=255`.
    ///
    /// With the process's kernel ([`Kernel::get`]): a 4K frame is 25 million channels, which
    /// the portable loop (a lookup per channel) took about 35 ms over on this project's 2-core
    /// machine, more than the synthetic camera's frame time by itself.
    pub fn apply_srgb8(&self, bytes: &mut [u8], seed: u64) {
        self.apply_srgb8_with(Kernel::get(), bytes, seed);
    }

    /// [`FrameNoise::apply_srgb8`] with `kernel` (AVX2: eight channels at a time, the codes'
    /// standard deviations gathered from the table; bit for bit the portable loop, the same
    /// multiply, add and truncation in the same order).
    pub fn apply_srgb8_with(&self, kernel: Kernel, bytes: &mut [u8], seed: u64) {
        if self.level <= 0.0 {
            return;
        }
        let sigma = &self.code_sigma;
        let mut at = (hash4(seed, 0x0ff5e7, 0, 0) as usize) % NOISE_TABLE;
        let mut rest = bytes;
        while !rest.is_empty() {
            let run = (NOISE_TABLE - at).min(rest.len());
            let (b, tail) = rest.split_at_mut(run);
            let z = &self.z[at..at + run];
            match kernel {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: an `Avx2` kernel exists only on a CPU found to have AVX2; `b` and `z`
                // have the same length.
                Kernel::Avx2(_) => unsafe { avx2_noise::srgb8(b, z, sigma) },
                _ => noise_srgb8(b, z, sigma),
            }
            rest = tail;
            at = 0;
        }
    }

    /// A bracketed HDR probe frame (linear RGB, in units of the longest exposure's full scale,
    /// as [`bracketed_hdr`] merges it) with this frame's noise, in place: each pixel shot again in
    /// the exposure of [`BRACKET`] it comes from (the longest one with no channel saturated),
    /// noise added at that exposure, quantized to its 8 bits and scaled back.
    pub fn apply_bracketed(&self, values: &mut [f32], seed: u64) {
        if self.level <= 0.0 {
            return;
        }
        // The 8-bit level at which a shot counts as saturated, as linear light.
        let saturated = self.decode[250];
        let mut exposure = 1.0f32;
        self.for_each(values.len(), seed ^ 0x9e37_79b9, |i, z| {
            if i % 3 == 0 {
                let px = &values[i..i + 3];
                let brightest = px[0].max(px[1]).max(px[2]);
                exposure = *BRACKET
                    .iter()
                    .find(|&&e| brightest * e < saturated)
                    .unwrap_or(&BRACKET[BRACKET.len() - 1]);
            }
            let v = values[i];
            if !v.is_finite() {
                return;
            }
            let x = v * exposure;
            let code = self.encoder.encode(x + self.sigma(x) * z);
            values[i] = self.decode[usize::from(code)] / exposure;
        });
    }
}

/// `c ← trunc(clamp(c + σ_c·z + ½, 0, 255))` for each code `c` and its `z` (the portable loop).
fn noise_srgb8(bytes: &mut [u8], z: &[f32], sigma: &[f32; 256]) {
    for (b, &z) in bytes.iter_mut().zip(z) {
        let v = f32::from(*b) + sigma[usize::from(*b)] * z;
        *b = (v + 0.5).clamp(0.0, 255.0) as u8;
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2_noise {
    use std::arch::x86_64::*;

    /// [`super::noise_srgb8`] eight channels at a time, the rest by it.
    ///
    /// # Safety
    /// The CPU must support AVX2; `z` at least as long as `bytes`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn srgb8(bytes: &mut [u8], z: &[f32], sigma: &[f32; 256]) {
        assert!(z.len() >= bytes.len());
        let body = bytes.len() - bytes.len() % 8;
        let (half, lo, hi) = (
            _mm256_set1_ps(0.5),
            _mm256_setzero_ps(),
            _mm256_set1_ps(255.0),
        );
        for j in (0..body).step_by(8) {
            // SAFETY: j + 8 <= body <= both lengths: the 8 bytes and 8 floats at j are inside;
            // every code indexes the 256-entry table.
            unsafe {
                let c8 = _mm_loadl_epi64(bytes.as_ptr().add(j).cast());
                let c = _mm256_cvtepu8_epi32(c8);
                let s = _mm256_i32gather_ps::<4>(sigma.as_ptr(), c);
                let zv = _mm256_loadu_ps(z.as_ptr().add(j));
                // Multiply, then add (not fused), then + ½: the portable loop's roundings.
                let v = _mm256_add_ps(_mm256_cvtepi32_ps(c), _mm256_mul_ps(s, zv));
                let w = _mm256_min_ps(_mm256_max_ps(_mm256_add_ps(v, half), lo), hi);
                // Truncation toward zero, as `as u8` of a value in [0, 255].
                let q = _mm256_cvttps_epi32(w);
                let p16 =
                    _mm_packus_epi32(_mm256_castsi256_si128(q), _mm256_extracti128_si256::<1>(q));
                let p8 = _mm_packus_epi16(p16, p16);
                _mm_storel_epi64(bytes.as_mut_ptr().add(j).cast(), p8);
            }
        }
        super::noise_srgb8(&mut bytes[body..], &z[body..], sigma);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kernel's noisy frame equals the portable one byte for byte: 1.5 million channels
    /// (past the table's end, so the wrap to its start is crossed), every code, at the stated
    /// noise and at 20× it (most channels near 0 and 255 clamped), over several frames' seeds.
    #[test]
    fn every_kernel_adds_the_portable_noise() {
        let frame: Vec<u8> = (0..1_500_003u64)
            .map(|i| (hash4(9, i, 0, 0) % 256) as u8)
            .collect();
        for level in [1.0f32, 20.0] {
            let noise = FrameNoise::new(level);
            for seed in [0u64, 7, 123_456] {
                let mut want = frame.clone();
                noise.apply_srgb8_with(Kernel::Portable, &mut want, seed);
                assert_ne!(want, frame, "level {level}: no noise added");
                for kernel in [Kernel::detect(), Kernel::avx2().unwrap_or(Kernel::Portable)] {
                    let mut got = frame.clone();
                    noise.apply_srgb8_with(kernel, &mut got, seed);
                    let bad = got.iter().zip(&want).position(|(a, b)| a != b);
                    assert!(
                        bad.is_none(),
                        "{kernel:?} level {level} seed {seed}: first differs at {bad:?}"
                    );
                }
            }
        }
    }
}
