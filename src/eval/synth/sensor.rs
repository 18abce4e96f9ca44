//! Sensor effects: exposure, photon-like noise, 8-bit quantization with saturation, sRGB encoding.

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
