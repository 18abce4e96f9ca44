//! Colour: every transfer function and table relight uses, in one place. Camera and probe pixels
//! are 8-bit sRGB; all arithmetic is on linear values; only the output is encoded again.
//!
//! - [`srgb_to_linear`], [`linear_to_srgb`]: the sRGB transfer functions (IEC 61966-2-1);
//! - [`srgb8_to_linear_table`]: the decoding of every 8-bit code;
//! - [`Srgb8Encoder`]: linear → 8-bit by table, exactly `round(255 · linear_to_srgb(v))`;
//! - [`luminance`]: Rec. 709 luminance of linear RGB;
//! - [`primaries`]: linear RGB of other primaries and white points (an EXR's `chromaticities`)
//!   into the working space, linear Rec. 709 / sRGB primaries with a D65 white.

pub mod primaries;

use glam::Vec3;

/// sRGB transfer function, decoding: encoded `[0,1]` → linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB transfer function, encoding: linear → encoded `[0,1]` (input clamped to `[0,1]`; NaN → 0).
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The sRGB decoding of every 8-bit value.
pub fn srgb8_to_linear_table() -> [f32; 256] {
    let mut t = [0.0; 256];
    for (i, v) in t.iter_mut().enumerate() {
        *v = srgb_to_linear(i as f32 / 255.0);
    }
    t
}
/// 8-bit sRGB RGB bytes (`3·n` of them) decoded to `n` linear RGB pixels into `out` (cleared
/// first), by [`srgb8_to_linear_table`] (built once).
pub fn decode_srgb8_into(bytes: &[u8], out: &mut Vec<[f32; 3]>) {
    static TABLE: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(srgb8_to_linear_table);
    out.clear();
    out.extend(
        bytes
            .chunks_exact(3)
            .map(|c| [t[c[0] as usize], t[c[1] as usize], t[c[2] as usize]]),
    );
}

/// [`decode_srgb8_into`] into a new vector.
pub fn decode_srgb8(bytes: &[u8]) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(bytes.len() / 3);
    decode_srgb8_into(bytes, &mut out);
    out
}

/// Linear → 8-bit sRGB by table, exactly as `round(255 · linear_to_srgb(v))`.
///
/// `thresholds[k]` is the smallest linear value that encodes to at least `k`; a table of
/// [`ENCODE_BINS`] bins over `[0, 1]` gives the code at each bin's start, and since a bin (6e-5 wide)
/// is narrower than any code's linear width (≥ 3e-4, near black), one comparison with the next
/// threshold finishes the job.
#[derive(Debug, Clone)]
pub struct Srgb8Encoder {
    lut: Vec<u8>,
    thresholds: [f32; 257],
}

/// Bins of the encoder's table.
pub const ENCODE_BINS: usize = 16384;

impl Default for Srgb8Encoder {
    fn default() -> Self {
        let slow = |v: f32| (linear_to_srgb(v) * 255.0 + 0.5) as u8;
        let mut thresholds = [f32::INFINITY; 257];
        thresholds[0] = f32::NEG_INFINITY;
        for (k, t) in thresholds.iter_mut().enumerate().take(256).skip(1) {
            // Bisect for the first value that encodes to k.
            let (mut lo, mut hi) = (0.0f32, 1.0f32);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if usize::from(slow(mid)) >= k {
                    hi = mid
                } else {
                    lo = mid
                }
            }
            *t = hi;
        }
        let lut = (0..=ENCODE_BINS)
            .map(|i| slow(i as f32 / ENCODE_BINS as f32))
            .collect();
        Self { lut, thresholds }
    }
}

impl Srgb8Encoder {
    /// `thresholds[k]`: the smallest linear value that encodes to at least `k` (`−∞` at 0, `+∞`
    /// at 256): `encode(v)` is the largest `k` with `thresholds[k] ≤ v`.
    pub fn thresholds(&self) -> &[f32; 257] {
        &self.thresholds
    }

    /// Encode one linear value (NaN → 0, clamped to `[0, 1]`).
    #[inline]
    pub fn encode(&self, v: f32) -> u8 {
        let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
        let code = self.lut[(v * ENCODE_BINS as f32) as usize];
        if v >= self.thresholds[usize::from(code) + 1] {
            code + 1
        } else {
            code
        }
    }
}

/// Rec. 709 luminance of linear RGB.
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}
