//! The probe's azimuth from the sun (`relight calib probe`): a levelled probe (its optical axis on
//! the scene's vertical) can still be turned about that axis, and a turn by `ψ` turns every light
//! it sees by `ψ`. The camera sees the real shadow of a modelled occluder (a `[[scene.proxy]]`);
//! the sun the probe finds ([`super::SunDetector`]) casts a predicted shadow of that occluder
//! for each candidate `ψ` (one shadow ray per ground pixel towards `Rz(ψ)·ω_probe`). The fit is the
//! `ψ` whose predicted shadow overlaps the observed one best (intersection over union): the
//! observed shadow being the ground pixels whose irradiance `c/ρ` (camera luminance over the scene
//! model's albedo) is under half the ground's median. A 1° search over the whole turn, then
//! 0.02° steps within ±1.5° of the best; the middle of the best's plateau (across 0° too).

use crate::scene::{Camera, Scene, SurfaceKind};
use glam::{DMat3, DVec2, DVec3};
use rayon::prelude::*;

/// The fitted turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AzimuthFit {
    /// The turn about the scene's `z` to apply to the probe's orientation, degrees.
    pub degrees: f64,
    /// Overlap of the predicted and observed shadows at that turn.
    pub iou: f64,
    /// Ground pixels observed in shadow.
    pub shadow_pixels: usize,
}

/// Why the azimuth cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OrientError {
    /// The scene models no real occluder.
    #[error(
        "the scene has no [[scene.proxy]]: the probe's azimuth is fitted to the shadow of a real \
         occluder the scene models (a post, a wall), and there is none"
    )]
    NoProxy,
    /// Too little shadow on the ground.
    #[error(
        "only {0} ground pixels are in shadow in the camera frame: it needs the sun, and a \
         modelled occluder's shadow on the ground in view"
    )]
    NoShadow(usize),
    /// No candidate predicts any of the observed shadow.
    #[error(
        "no turn of the probe's sun puts a modelled occluder's shadow where the camera sees one"
    )]
    NoMatch,
}

/// `ψ` (degrees) turning `sun` (the probe's sun direction in the scene frame, through its current
/// orientation) so that the real occluders' shadow falls where `frame` (the camera's frame,
/// linear RGB, `camera`'s size) shows it.
///
/// # Errors
/// [`OrientError`]: no occluder modelled, no shadow seen, or no turn that matches it.
pub fn fit_probe_azimuth(
    camera: &Camera,
    scene: &Scene,
    frame: &[[f32; 3]],
    sun: DVec3,
) -> Result<AzimuthFit, OrientError> {
    if scene.proxies().mesh().triangles.is_empty() {
        return Err(OrientError::NoProxy);
    }
    let (w, h) = camera.size();
    let origin = camera.position.as_vec3();
    let lum = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    // Every second pixel each way: the ground points, their irradiance proxy.
    let ground: Vec<(glam::Vec3, f32)> = (0..h)
        .into_par_iter()
        .step_by(2)
        .flat_map_iter(|y| {
            (0..w).step_by(2).filter_map(move |x| {
                let d = camera.ray(DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5))?;
                let p = scene.intersect(origin, d, false)?;
                let a = lum(p.albedo.to_array());
                (p.kind == SurfaceKind::Ground && a > 0.0)
                    .then(|| (p.ray_origin(), lum(frame[(y * w + x) as usize]) / a))
            })
        })
        .collect();
    let mut e: Vec<f32> = ground.iter().map(|g| g.1).collect();
    e.sort_by(f32::total_cmp);
    let median = e.get(e.len() / 2).copied().unwrap_or(0.0);
    let observed: Vec<bool> = ground.iter().map(|g| g.1 < 0.5 * median).collect();
    let shadow_pixels = observed.iter().filter(|s| **s).count();
    if shadow_pixels < 20 {
        return Err(OrientError::NoShadow(shadow_pixels));
    }
    let iou = |deg: f64| -> f64 {
        let d = (DMat3::from_rotation_z(deg.to_radians()) * sun).as_vec3();
        let (inter, union) = ground
            .par_iter()
            .zip(&observed)
            .map(|(g, &o)| {
                let p = scene.blocked_by_real(g.0, d);
                (u64::from(p && o), u64::from(p || o))
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        if union == 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    };
    // The middle of the run of candidates tied with the best, around the best (a plateau of
    // equal overlap; `circular` when the candidates make a whole turn).
    let best_of = |candidates: Vec<f64>, circular: bool| -> (f64, f64) {
        let scores: Vec<f64> = candidates.iter().map(|&d| iou(d)).collect();
        let n = scores.len();
        let (k, top) = scores
            .iter()
            .copied()
            .enumerate()
            .fold((0, f64::MIN), |b, (i, v)| if v > b.1 { (i, v) } else { b });
        let tied = |i: usize| scores[i] >= top - 1e-12;
        let step = |i: usize, back: bool| -> Option<usize> {
            match (back, circular) {
                (true, true) => Some((i + n - 1) % n),
                (false, true) => Some((i + 1) % n),
                (true, false) => i.checked_sub(1),
                (false, false) => (i + 1 < n).then_some(i + 1),
            }
        };
        let (mut lo, mut hi) = (0usize, 0usize);
        let mut i = k;
        while let Some(j) = step(i, true).filter(|&j| tied(j) && lo + 1 < n) {
            lo += 1;
            i = j;
        }
        i = k;
        while let Some(j) = step(i, false).filter(|&j| tied(j) && lo + hi + 1 < n) {
            hi += 1;
            i = j;
        }
        let d = if n > 1 {
            candidates[1] - candidates[0]
        } else {
            0.0
        };
        (candidates[k] + 0.5 * (hi as f64 - lo as f64) * d, top)
    };
    let (coarse, top) = best_of((0..360).map(f64::from).collect(), true);
    if top <= 0.0 {
        return Err(OrientError::NoMatch);
    }
    let (fine, top) = best_of(
        (-75..=75).map(|k| coarse + 0.02 * f64::from(k)).collect(),
        false,
    );
    let degrees = (fine + 180.0).rem_euclid(360.0) - 180.0;
    Ok(AzimuthFit {
        degrees,
        iou: top,
        shadow_pixels,
    })
}
