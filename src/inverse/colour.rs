//! The colour of shadows, measured in a photograph (paper §3.4): how a surface's shadows shift
//! colour as they darken, so that inserted shadows shift alike.
//!
//! On one surface of uniform albedo (the ground, albedo divided out), a lit pixel shows the
//! unoccluded value `Ū_c` and a shadowed one `I_c`; their per-channel ratio `o_c = I_c / Ū_c` is
//! modelled as a power of the luminance ratio `o = lum(I)/lum(Ū)`:
//!
//! ```text
//! o_c = o^γ_c,   γ_c = Σ ln o · ln o_c / Σ (ln o)²   (least squares through the origin in log-log)
//! ```
//!
//! `γ_c < 1` keeps channel `c` brighter in shadow than luminance (blue shadows under a blue sky, or
//! a painter's cool shadows), `γ_c > 1` darkens it more. [`crate::composite::Compositor::
//! with_shadow_colour`] applies it to the inserted shadows. `Ū` is the median of the ground's
//! observed pixels that no cell reaches occluded; the fit uses the ground's shadowed pixels with
//! `o` in `[MIN_RATIO, MAX_RATIO]` (deep enough to carry a colour, lit enough to be above noise).

use super::observe::Observation;
use crate::color::luminance;
use glam::Vec3;

/// Shadowed pixels darker than this luminance ratio are left out (noise and 8-bit steps).
pub const MIN_RATIO: f32 = 0.05;
/// Shadowed pixels lighter than this are left out (no colour to measure).
pub const MAX_RATIO: f32 = 0.9;

/// A measured shadow colour transfer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowColour {
    /// `γ` per channel.
    pub gamma: [f32; 3],
    /// Shadowed ground pixels it was fitted on.
    pub pixels: usize,
    /// RMS of `ln o_c − γ_c ln o` over them (how well a power law describes the shift).
    pub rms_log_error: f32,
}

/// Measure the shadow colour of `linear` (a linear camera frame of the observation's size) on the
/// observation's ground pixels; `None` if fewer than 16 lit or shadowed ground pixels are usable.
pub fn measure(obs: &Observation, linear: &[[f32; 3]]) -> Option<ShadowColour> {
    let value = |j: usize| -> Option<Vec3> {
        let v = Vec3::from(linear[obs.pixels[j] as usize]) / obs.albedo[j].max(Vec3::splat(1e-3));
        (v.is_finite()
            && v.min_element() > 0.0
            && linear[obs.pixels[j] as usize].iter().all(|c| *c < 0.98))
        .then_some(v)
    };
    let lit: Vec<Vec3> = (0..obs.pixels.len())
        .filter(|&j| obs.on_ground[j] && !obs.shadowed[j])
        .filter_map(value)
        .collect();
    if lit.len() < 16 {
        return None;
    }
    let median = |c: usize| {
        let mut v: Vec<f32> = lit.iter().map(|p| p[c]).collect();
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let u = Vec3::new(median(0), median(1), median(2));
    let lu = luminance(u);
    let pairs: Vec<(f32, Vec3)> = (0..obs.pixels.len())
        .filter(|&j| obs.on_ground[j] && obs.shadowed[j])
        .filter_map(value)
        .filter_map(|v| {
            let o = luminance(v) / lu;
            (MIN_RATIO..=MAX_RATIO)
                .contains(&o)
                .then(|| (o.ln(), (v / u).to_array().map(f32::ln).into()))
        })
        .collect();
    if pairs.len() < 16 {
        return None;
    }
    let sxx: f32 = pairs.iter().map(|(x, _)| x * x).sum();
    let gamma: [f32; 3] =
        std::array::from_fn(|c| pairs.iter().map(|(x, y)| x * y[c]).sum::<f32>() / sxx);
    let sse: f32 = pairs
        .iter()
        .map(|(x, y)| (0..3).map(|c| (y[c] - gamma[c] * x).powi(2)).sum::<f32>())
        .sum();
    Some(ShadowColour {
        gamma,
        pixels: pairs.len(),
        rms_log_error: (sse / (3 * pairs.len()) as f32).sqrt(),
    })
}
