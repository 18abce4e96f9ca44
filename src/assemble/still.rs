//! One photograph lit as `relight run` lights a camera frame (`relight still`): the same
//! [`RunMode`], [`RunParts`] and [`crate::pipeline::Method::update`], so that `[run] sun`, the
//! cut, pruning, the light filter, a harmonic-image object and the bundle's bounces act on a still
//! exactly as on a live frame. Only the light's input differs: the photo itself (its shadows
//! solved for the light) or a probe image taken with it, and the blend runs on the CPU.

use super::{AssembleError, RunParts};
use crate::bundle::Bundle;
use crate::config::Pipeline;
use crate::gpu::Backend;
use crate::inverse::{Observation, ShadowSettings};
use crate::pipeline::{LightChoice, Lighting};
use crate::stream::{ProbeData, ProbeImage};
use std::path::Path;

/// Where a still's light comes from.
pub enum StillLight<'a> {
    /// The photo's own shadows, with these solver settings and, in place of the scene model's
    /// (or the pipeline's `[run] light` albedo map), this albedo map.
    Shadows {
        /// Solver settings (`--pixels`).
        settings: ShadowSettings,
        /// `--albedo`.
        albedo: Option<&'a Path>,
    },
    /// A probe image taken with the photo, and the factor from its linear values to the photo's.
    Probe {
        /// The probe image.
        image: ProbeImage,
        /// `--probe-scale`.
        scale: f32,
    },
}

/// A still's lighting, and what was solved from.
pub struct StillLit {
    /// The lighting update of the photo: its sums (the disks of `[run] sun` added), gain map and,
    /// from shadows, the solve's figures (`lighting.shadow`).
    pub lighting: Lighting,
    /// The pixels the light was solved from (from shadows).
    pub observation: Option<Observation>,
    /// Whether the sun and lamps were sources of their own.
    pub sun: bool,
}

/// Light `photo` (8-bit sRGB of `p`'s camera size) for `bundle` (`p`'s), from `light`; `say` is
/// told what each part is, as `relight run` prints them.
///
/// # Errors
/// [`AssembleError`] naming the pipeline file or the input at fault: `[run]` choices that do not
/// combine, a scene without real occluders for the light from shadows, an albedo map that does
/// not fit, a probe image that does not fit its calibration.
pub fn light_still(
    p: &Pipeline,
    bundle: &Bundle,
    photo: &[u8],
    light: StillLight<'_>,
    say: &dyn Fn(&str),
) -> Result<StillLit, AssembleError> {
    let mut mode = p
        .mode(Some(Backend::Cpu))
        .map_err(AssembleError::Mismatch)?;
    let sun = p.file.run.sun;
    mode.light = match (&light, sun) {
        (StillLight::Shadows { settings, .. }, Some(s)) => {
            LightChoice::ShadowsWithSun(*settings, s)
        }
        (StillLight::Shadows { settings, .. }, None) => LightChoice::Shadows(*settings),
        (StillLight::Probe { .. }, Some(s)) => LightChoice::ProbeWithSun(s),
        (StillLight::Probe { .. }, None) => LightChoice::Probe,
    };
    let calib = super::probe_calib(p)?;
    let mut parts = RunParts::new(p, bundle, &calib, mode, say)?;
    let (w, h) = p.camera.size();
    let input = match light {
        StillLight::Shadows { albedo, .. } => {
            if let (Some(f), Some(s)) = (albedo, parts.shadow_light_mut()) {
                super::apply_albedo_map(s, (w, h), f)?;
            }
            ProbeImage {
                width: w,
                height: h,
                data: ProbeData::Srgb8(photo.to_vec()),
                ..ProbeImage::new(0, 0)
            }
        }
        StillLight::Probe { image, scale } => scaled(image, scale),
    };
    let observation = parts.shadow_light().map(|s| s.observation().clone());
    let has_sun = parts.has_sun();
    let method = parts.method(false);
    let mut state = method.new_state();
    let mut lighting = Lighting::default();
    method
        .update(&input, &mut state, &mut lighting)
        .map_err(|e| AssembleError::Mismatch(e.to_string()))?;
    // The search for suns adds pixels to the solver's observation: report the one solved from.
    let observation = state
        .shadow_light()
        .map(|s| s.observation().clone())
        .or(observation);
    Ok(StillLit {
        lighting,
        observation,
        sun: has_sun,
    })
}

/// `image`'s values times `scale`, as linear floats (an sRGB image decoded first).
fn scaled(image: ProbeImage, scale: f32) -> ProbeImage {
    if scale == 1.0 {
        return image;
    }
    let linear: Vec<f32> = match &image.data {
        ProbeData::Linear(v) => v.iter().map(|x| x * scale).collect(),
        ProbeData::Srgb8(b) => crate::color::decode_srgb8(b)
            .into_iter()
            .flat_map(|p| p.map(|x| x * scale))
            .collect(),
    };
    ProbeImage {
        data: ProbeData::Linear(linear),
        ..image
    }
}
