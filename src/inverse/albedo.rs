//! A textured surface's albedo from a clip under changing light (paper §3.2, unknown reflectance):
//! the bilinear problem
//!
//! ```text
//! I_tj = ρ_j Σ_i T_ji L_ti        (frame t, pixel j, per channel)
//! ```
//!
//! solved by alternation: with `ρ` fixed, each frame's light `L_t` is the regularized NNLS of
//! [`super::solve`]; with every `L_t` fixed, each pixel's albedo is its own least-squares ratio
//! `ρ_j = Σ_t I_tj P_tj / Σ_t P_tj²`, `P_tj = Σ_i T_ji L_ti`, over the frames where the pixel is
//! usable. A shadow that moves across the surface is what separates the two: a dark pixel that is
//! dark in every frame could be dark paint or a permanent shadow, one that is dark only while a
//! shadow crosses it is lit paint. `ρ` and `L` share one scale (`ρ·s`, `L/s` fit alike), fixed here
//! by the mean albedo the caller gives the ground's pixels (a grey card's, or the setting of a
//! uniform floor): not the real occluders' faces, whose albedo a clip does not determine (only
//! they see the low cells), and which would hand their drift to the floor's scale.
//!
//! With a sun ([`AlbedoSuns`], the pipeline's `[run] sun`), each frame's light is the cells and
//! the suns found in that frame's shadows ([`super::sun`]): a 0.53° sun on a 7° cell casts the
//! cell's soft penumbra, and beside an occluder's base — where its shadow starts in every frame —
//! that misfit is the pixel's albedo error.
//!
//! **Accelerated.** Beside an occluder a pixel's albedo and the light of the cells the occluder
//! hides from it trade against each other: from the true albedo one round lands 0.33 % from it
//! beside the post (measured with a one-off driver that started the fit there), but from a uniform
//! start the plain alternation shrinks that error by about 1 % a round (3.0 % after 8 rounds,
//! `tests/shadows_bounce.rs` at commit 1b89e5b; 2.6 % after 24, the driver). Each round's albedo is
//! therefore the Anderson combination of the last four steps (five iterates, [`super::anderson`]),
//! rescaled to the mean: on the checker floor with a post and one bounce, with the disks, beside
//! the post 2.59 % after 24 rounds (`relight albedo`'s default), 1.76 % against the truth
//! renderer's earlier 8 × 8 disks (a one-off driver measured 2.72 % after 8 and 2.14 % after 16
//! then); on the cells alone 5.13 %, the cells' penumbra misfit being where the joint fit's
//! minimum is (`tests/shadows_bounce.rs`).

use super::anderson::Anderson;
use super::observe::Observation;
use super::solve::{ShadowLight, SourceColumn};
use super::sun::SunSearch;
use crate::scene::{Camera, Scene};
use glam::{DVec3, Vec3};

/// The suns of an albedo fit: searched for in each frame's shadows in every round until one is
/// found (from a uniform start the albedo's misfit can hide it), its disks (and so their columns,
/// which the albedo does not change) then kept for the later rounds. No pixels are added along
/// their edges: the fit is of the observation's pixels.
#[derive(Debug, Clone, Copy)]
pub struct AlbedoSuns<'a> {
    /// The camera the observation was made with.
    pub camera: &'a Camera,
    /// The scene model (the disks' shadows are traced in it).
    pub scene: &'a Scene,
    /// How they are searched for (`[run] sun`'s sources and directions per side).
    pub search: SunSearch,
}

/// Largest albedo an albedo map may hold: a surface reflects at most what reaches it; the margin
/// is for a fit's noise on white paint.
pub const MAX_ALBEDO: f32 = 1.5;

/// Smallest albedo a map holds (the frame is divided by it).
pub const MIN_ALBEDO: f32 = 1e-3;

/// The fitted albedo.
#[derive(Debug, Clone, PartialEq)]
pub struct AlbedoFit {
    /// Per observed pixel.
    pub albedo: Vec<Vec3>,
    /// Per observed pixel: `Σ_t P_tj²` of the last round, green (how much light it was seen under:
    /// small where it was in shadow in every frame).
    pub exposure: Vec<f64>,
    /// Frames that determined their light, in the last round.
    pub frames_used: usize,
    /// Largest relative change of an albedo in the last round (convergence).
    pub last_change: f64,
}

/// Fit the albedo of `light`'s observed pixels to `frames` (linear camera frames of the
/// observation's size) over `rounds` alternations, starting from a uniform `mean` (which also
/// fixes the scale: the fitted albedo's mean over the ground's pixels,
/// [`Observation::scale_pixels`], is `mean`, per channel). Leaves
/// `light` solving with the fitted albedo.
pub fn fit_albedo(
    light: &mut ShadowLight,
    frames: &[Vec<[f32; 3]>],
    mean: Vec3,
    rounds: usize,
) -> AlbedoFit {
    fit_albedo_with(light, frames, mean, rounds, None, |_| {})
}

/// [`fit_albedo`], each frame's light with the suns of `suns` when given, calling `on_round` with
/// the number of each round done (a progress bar).
pub fn fit_albedo_with(
    light: &mut ShadowLight,
    frames: &[Vec<[f32; 3]>],
    mean: Vec3,
    rounds: usize,
    suns: Option<AlbedoSuns<'_>>,
    mut on_round: impl FnMut(usize),
) -> AlbedoFit {
    let m = light.observation().pixels.len();
    // Per frame, the columns of the suns found in its shadows (once found).
    let mut disks: Vec<Option<Vec<SourceColumn>>> = vec![None; frames.len()];
    let suns = suns.map(|s| AlbedoSuns {
        search: SunSearch {
            edge_pixels: 0,
            ..s.search
        },
        ..s
    });
    let mut albedo = vec![mean; m];
    let mut fit = AlbedoFit {
        albedo: albedo.clone(),
        exposure: vec![0.0; m],
        frames_used: 0,
        last_change: f64::INFINITY,
    };
    let mut anderson = Anderson::new(4);
    for round in 0..rounds.max(1) {
        light.set_albedo(albedo.clone());
        light.reset();
        let (mut num, mut den) = (vec![DVec3::ZERO; m], vec![DVec3::ZERO; m]);
        let mut used = 0;
        for (frame, found) in frames.iter().zip(&mut disks) {
            let est = match (&suns, found.as_ref()) {
                (Some(_), Some(columns)) => light.estimate_with(frame, columns),
                (Some(s), None) => {
                    light.forget_suns();
                    let est = light.estimate_with_suns(frame, s.camera, s.scene, &s.search);
                    if est.observable && !est.suns.is_empty() {
                        *found = Some(light.found.columns.clone());
                    }
                    est
                }
                _ => light.estimate(frame),
            };
            if !est.observable {
                continue;
            }
            used += 1;
            let mut p = light.predict(&est.radiance);
            // The suns' light: `Σ_k s_jk σ_k` per channel.
            for (col, sigma) in found.iter().flatten().zip(&est.extra_radiance) {
                let sigma = sigma.as_dvec3();
                for (j, pj) in p.iter_mut().enumerate() {
                    *pj += DVec3::new(
                        col.channel(0)[j] * sigma.x,
                        col.channel(1)[j] * sigma.y,
                        col.channel(2)[j] * sigma.z,
                    );
                }
            }
            for (j, &px) in light.observation().pixels.iter().enumerate() {
                let v = frame[px as usize];
                for c in 0..3 {
                    if v[c].is_finite() && v[c] >= 0.0 && v[c] < light.settings().saturation {
                        num[j][c] += f64::from(v[c]) * p[j][c];
                        den[j][c] += p[j][c] * p[j][c];
                    }
                }
            }
        }
        let mut next: Vec<DVec3> = (0..m)
            .map(|j| {
                DVec3::from_array(std::array::from_fn(|c| {
                    if den[j][c] > 0.0 {
                        num[j][c] / den[j][c]
                    } else {
                        f64::from(albedo[j][c])
                    }
                }))
            })
            .collect();
        // The scale: the mean albedo over the ground's pixels is the caller's.
        let anchors = light.observation().scale_pixels();
        rescale_to_mean(&mut next, &anchors, mean);
        // The alternation crawls along the mode where an albedo beside an occluder and the
        // light of the cells it hides from there trade against each other: accelerated.
        let x: Vec<f64> = albedo
            .iter()
            .flat_map(|v| v.as_dvec3().to_array())
            .collect();
        let g: Vec<f64> = next.iter().flat_map(|v| v.to_array()).collect();
        if let Some(y) = anderson.step(&x, &g) {
            for (j, v) in next.iter_mut().enumerate() {
                *v = DVec3::new(y[3 * j], y[3 * j + 1], y[3 * j + 2]);
            }
            // An affine combination of steps that each have the mean has it too; rescaled
            // against rounding only.
            rescale_to_mean(&mut next, &anchors, mean);
        }
        let change = next
            .iter()
            .zip(&albedo)
            .map(|(a, b)| {
                ((*a - b.as_dvec3()).abs() / b.as_dvec3().max(DVec3::splat(1e-6))).max_element()
            })
            .fold(0.0, f64::max);
        albedo = next.iter().map(|v| v.as_vec3()).collect();
        fit = AlbedoFit {
            albedo: albedo.clone(),
            exposure: den.iter().map(|d| d.y).collect(),
            frames_used: used,
            last_change: change,
        };
        on_round(round + 1);
    }
    light.set_albedo(albedo);
    fit
}

/// `albedo` scaled per channel so that its mean over the pixels `anchors` is `mean` (the fit's
/// one scale, shared with the light).
fn rescale_to_mean(albedo: &mut [DVec3], anchors: &[usize], mean: Vec3) {
    let sum: DVec3 = anchors.iter().map(|&j| albedo[j]).sum();
    let scale = mean.as_dvec3() * anchors.len() as f64 / sum.max(DVec3::splat(1e-300));
    for v in albedo {
        *v *= scale;
    }
}

/// `fit` (of `obs`'s pixels) as a row-major map of the camera frame: the fitted albedo, clamped
/// to `[MIN_ALBEDO, MAX_ALBEDO]`, at the observed pixels and `fill` elsewhere. What `relight
/// albedo` writes and `[run] light = { kind = "shadows", albedo = … }` reads back.
pub fn albedo_map(fit: &AlbedoFit, obs: &Observation, fill: Vec3) -> Vec<[f32; 3]> {
    let mut map = vec![fill.to_array(); obs.width as usize * obs.height as usize];
    for (&px, a) in obs.pixels.iter().zip(&fit.albedo) {
        map[px as usize] = a
            .clamp(Vec3::splat(MIN_ALBEDO), Vec3::splat(MAX_ALBEDO))
            .to_array();
    }
    map
}
