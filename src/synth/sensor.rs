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
