//! The composite: a camera frame plus the blended frames → the augmented frame.
//!
//! Per pixel `p` of an 8-bit sRGB camera frame `C`:
//!
//! ```text
//! object pixel:     out = encode(ρ(p) ⊙ Σ r_i T°_i(p))                      (= I_o)
//! influence pixel:  out = encode(decode(C(p)) ⊙ (1 − Σ r_i D_i / Σ r_i Tˢ_i))  (= C · I_o / I_s)
//! any other pixel:  out = C(p), bit for bit
//! ```
//!
//! The ratio is computed as `1 − D/S` (the albedo cancels) and kept within `[0, MAX_GAIN]`: below 1
//! where the object shades the floor, above 1 where it reflects light onto it (a bake with
//! `bounces`, where `D < 0`); negative ratios (rounding) are 0. Only the output saturates, at code
//! 255.
//! Where `Σ r_i Tˢ_i ≤` [`MIN_UNSHADOWED`] the model sees no light reaching the real surface, the ratio
//! is undefined and the camera pixel is kept (ratio 1). Non-finite blends (which a sanitized probe
//! never produces) give ratio 1 on influence pixels and black on object pixels: no NaN reaches an
//! output pixel.

mod apply;
pub mod exposure;
mod gain;
mod kernel;
mod levels;
pub mod overlay;
mod plan;
mod power;
mod ratio;
mod table;

pub use gain::GainMap;
pub use kernel::LookupKernel;
pub use levels::{
    GAIN_ONE, LEVELS_PER_OCTAVE, MAX_GAIN, TOP_LEVEL, gain_of_level, level_tables, quantize_gain,
};
pub use plan::{BAND_ROWS, CompositePlan, SLOT_NONE, SLOT_OBJECT};
pub use ratio::ratio_levels;
pub use table::ApplyTable;

use crate::blend::BlendSums;
use crate::bundle::Bundle;
use crate::color::srgb8_to_linear_table;
pub use crate::color::{ENCODE_BINS, Srgb8Encoder};

/// Below this unshadowed sum a pixel counts as unlit and keeps the camera's value. It only has to
/// keep `D/S` away from 0/0: any positive sum has a well-defined ratio in f32.
pub const MIN_UNSHADOWED: f32 = 1e-30;

/// A camera frame that does not fit the bundle.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CompositeError {
    /// Blended sums that do not belong to this bundle.
    #[error(
        "blend has {got} object / {got_influence} influence pixels, the bundle {expected} / {expected_influence}"
    )]
    WrongBlend {
        /// Object pixels in the blend.
        got: usize,
        /// Influence pixels in the blend.
        got_influence: usize,
        /// Object pixels in the bundle.
        expected: usize,
        /// Influence pixels in the bundle.
        expected_influence: usize,
    },
    /// Wrong size.
    #[error(
        "camera frame is {got_width}x{got_height} ({got_bytes} bytes) but the bundle is {width}x{height} (RGB8 needs {expected} bytes)"
    )]
    WrongSize {
        /// Bundle width.
        width: u32,
        /// Bundle height.
        height: u32,
        /// Frame width.
        got_width: u32,
        /// Frame height.
        got_height: u32,
        /// Frame bytes.
        got_bytes: usize,
        /// Bytes needed.
        expected: usize,
    },
}

/// Composites frames for one bundle; holds the decode and encode tables.
#[derive(Debug, Clone)]
pub struct Compositor {
    decode: [f32; 256],
    encoder: Srgb8Encoder,
    shadow_colour: Option<[f32; 3]>,
}

impl Default for Compositor {
    fn default() -> Self {
        Self {
            decode: srgb8_to_linear_table(),
            encoder: Srgb8Encoder::default(),
            shadow_colour: None,
        }
    }
}

impl Compositor {
    /// A compositor whose inserted shadows take a measured colour transfer (paper §3.4,
    /// [`crate::inverse::colour`]): channel `c` of a shadowed pixel is multiplied by `q^γ_c`,
    /// with `q = 1 − lum(D)/lum(S)` the shadow's luminance ratio, instead of by its own ratio
    /// `1 − D_c/S_c`. `γ = (1, 1, 1)` darkens every channel alike.
    pub fn with_shadow_colour(gamma: [f32; 3]) -> Self {
        Self {
            shadow_colour: Some(gamma),
            ..Self::default()
        }
    }
}

/// The shadow ratio `1 − d/s`, guarded and clamped to `[0, MAX_GAIN]` as the module docs say.
#[inline]
pub fn shadow_ratio(d: f32, s: f32) -> f32 {
    if s.is_nan() || s <= MIN_UNSHADOWED || !d.is_finite() || !s.is_finite() {
        return 1.0;
    }
    (1.0 - d / s).clamp(0.0, MAX_GAIN)
}

impl Compositor {
    /// Composite `camera` (RGB8, `width × height`) with `sums` into `out` (same size).
    ///
    /// # Errors
    /// [`CompositeError`] when the frame's size differs from the bundle's, or `sums` is not a blend of
    /// this bundle.
    pub fn composite(
        &self,
        bundle: &Bundle,
        sums: &BlendSums,
        camera: &[u8],
        width: u32,
        height: u32,
        out: &mut Vec<u8>,
    ) -> Result<(), CompositeError> {
        let _span = tracing::debug_span!("composite").entered();
        let h = bundle.header();
        let expected = 3 * h.width as usize * h.height as usize;
        if (width, height) != (h.width, h.height) || camera.len() != expected {
            return Err(CompositeError::WrongSize {
                width: h.width,
                height: h.height,
                got_width: width,
                got_height: height,
                got_bytes: camera.len(),
                expected,
            });
        }
        let region = bundle.region();
        let (no, ni) = (region.object.len(), region.influence.len());
        if sums.object.len() != no
            || !(sums.object_radiance.is_empty() || sums.object_radiance.len() == no)
            || sums.unshadowed.len() != ni
            || sums.shadow.len() != ni
        {
            return Err(CompositeError::WrongBlend {
                got: sums.object.len(),
                got_influence: sums.unshadowed.len().min(sums.shadow.len()),
                expected: no,
                expected_influence: ni,
            });
        }
        out.clear();
        out.extend_from_slice(camera);
        for (k, &p) in region.object.pixels.iter().enumerate() {
            let v = sums.object_at(k, bundle.albedo(false, k));
            let o = 3 * p as usize;
            for (c, &v) in v.iter().enumerate() {
                out[o + c] = if v.is_finite() {
                    self.encoder.encode(v)
                } else {
                    0
                };
            }
        }
        for (k, &p) in region.influence.pixels.iter().enumerate() {
            let (d, s) = (sums.shadow[k], sums.unshadowed[k]);
            let o = 3 * p as usize;
            let lum_ratio = self.shadow_colour.map(|g| {
                let q = shadow_ratio(
                    crate::color::luminance(glam::Vec3::from(d)),
                    crate::color::luminance(glam::Vec3::from(s)),
                );
                g.map(|gc| q.powf(gc))
            });
            for c in 0..3 {
                let ratio = match lum_ratio {
                    Some(r) => r[c],
                    None => shadow_ratio(d[c], s[c]),
                };
                if ratio != 1.0 {
                    out[o + c] = self
                        .encoder
                        .encode(self.decode[camera[o + c] as usize] * ratio);
                }
            }
        }
        Ok(())
    }
}
