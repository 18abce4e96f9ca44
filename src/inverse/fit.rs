//! Is the photo of the modelled scene? The scene-fit check on a solved frame.
//!
//! When the photo shows the scene the pipeline models (its camera, pose, ground and occluders),
//! the solved light explains the observed pixels to within the camera's noise and the model's own
//! bias (a sky's detail finer than a cell, bounced light the bundle lacks). When it does not (a
//! photo of another scene, a bumped camera, a moved occluder), the pixels where the model puts a
//! shadow edge, an occluder's face or the floor disagree with the photo by a large fraction of the
//! scene's level, and no light can mend them: the misfit is local, so it is counted per pixel.
//!
//! For observed pixel `j` with usable green value `I_j` and the solve's prediction `Î_j`
//! ([`ShadowLight::fitted`]), the error relative to the frame's level is
//!
//! ```text
//! e_j = |Î_j − I_j| / Ī,        Ī = mean_j I_j  over the usable pixels,
//! ```
//!
//! and two fractions of the usable pixels are counted: the **broad misfit**, `e_j > 15 %` (a
//! photo of another scene: most pixels are off by a fair fraction) and the **local misfit**,
//! `e_j > 40 %` (a bumped camera or a moved occluder: a band along the edges is off by nearly the
//! scene's level, which no light mends). A scaled exposure scales `Î`, `I` and `Ī` alike (the light
//! absorbs it), so neither depends on it, and the camera's noise (σ ≤ 2 % of full scale, a few
//! percent of `Ī`) does not reach either level: what a matching photo leaves above them is the
//! model's own bias (a sun smeared over its cell, bounced light the bundle lacks).
//!
//! The limits are measured (`tests/scene_fit.rs`; the table in docs/shadows.md, "Does the photo
//! fit the scene?"): on 20 photos of the modelled scene (noise σ = 0.5–2 %, procedural skies and
//! lat-long maps, with and without bounced light) the broad misfit is at most 2.0 % and the local
//! at most 0.1 %; on 20 that are not (another scene, real photographs of an office, the post moved
//! 30 cm, the camera moved 5 cm or turned 2°) the broad misfit is at least 90 % where the local is
//! below 0.27 %, and the local at least 0.27 % elsewhere.

use super::{ShadowEstimate, ShadowLight};

/// The broad misfit's level: a pixel off by more than this fraction of the frame's mean.
pub const BROAD_LEVEL: f64 = 0.15;

/// The most broad misfit a photo of the modelled scene has: 10× the largest measured on matching
/// photos (2.0 %), and below a quarter of the smallest on other scenes (90 %).
pub const MAX_BROAD: f64 = 0.2;

/// The local misfit's level: a pixel off by more than this fraction of the frame's mean.
pub const LOCAL_LEVEL: f64 = 0.4;

/// The most local misfit a photo of the modelled scene has: twice the largest measured on
/// matching photos (0.1 %, a sun's shadow edge smeared by its cell), below the smallest of a
/// camera moved 5 cm or turned 2° (0.27 %). At 3000 observed pixels that is 6 pixels: the margin
/// is thin (3 against 8 pixels), see docs/shadows.md.
pub const MAX_LOCAL: f64 = 0.002;

/// How well one frame's solved light explains its observed pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneFit {
    /// The solve's relative RMS residual ([`ShadowEstimate::residual`]).
    pub residual: f64,
    /// The fraction of usable observed pixels whose error exceeds [`BROAD_LEVEL`].
    pub broad: f64,
    /// The fraction of usable observed pixels whose error exceeds [`LOCAL_LEVEL`].
    pub local: f64,
    /// The pixels (frame indices, row-major) off by more than [`BROAD_LEVEL`], for an overlay.
    pub misfit_pixels: Vec<u32>,
    /// Usable observed pixels.
    pub pixels: usize,
}

impl SceneFit {
    /// Whether the frame fits the modelled scene ([`MAX_BROAD`], [`MAX_LOCAL`]).
    pub fn fits(&self) -> bool {
        self.broad <= MAX_BROAD && self.local <= MAX_LOCAL
    }

    /// What a refusal says: the figures and the likely causes.
    pub fn explain(&self) -> String {
        format!(
            "of the {} observed pixels, {:.1} % are off by more than {:.0} % of the scene's level \
             and {:.2} % by more than {:.0} % (a photo of the modelled scene: at most {:.0} % and \
             {:.1} %; fit residual {:.1} %): the photo does not match the pipeline's scene. \
             Likely causes: {}",
            self.pixels,
            100.0 * self.broad,
            100.0 * BROAD_LEVEL,
            100.0 * self.local,
            100.0 * LOCAL_LEVEL,
            100.0 * MAX_BROAD,
            100.0 * MAX_LOCAL,
            100.0 * self.residual,
            if self.broad > MAX_BROAD {
                "a photo of another scene or from another camera, the wrong pipeline, a \
                 textured floor that the scene model calls one colour (fit its albedo with \
                 `relight albedo` and give the map), or an exposure far off (clipped)"
            } else {
                "the camera moved or turned since its pose was measured (`relight calib pose`, \
                 then `relight calib check` to see the model drawn on the photo), or a real \
                 occluder moved (the scene model's [[scene.proxy]])"
            }
        )
    }
}

/// The scene fit of `est`, the estimate `light` solved from camera frame `linear` (linear RGB,
/// full scale 1, the camera's size).
///
/// # Panics
/// If `linear` is not of the observation's size.
pub fn scene_fit(light: &ShadowLight, est: &ShadowEstimate, linear: &[[f32; 3]]) -> SceneFit {
    let obs = light.observation();
    assert_eq!(
        linear.len(),
        (obs.width * obs.height) as usize,
        "a frame of the camera's size"
    );
    let fitted = light.fitted(est);
    let saturation = light.settings().saturation;
    let usable: Vec<(u32, f64, f64)> = obs
        .pixels
        .iter()
        .zip(&fitted)
        .filter_map(|(&p, f)| {
            let v = linear[p as usize][1];
            (v.is_finite() && v >= 0.0 && v < saturation).then_some((p, f64::from(v), f.y))
        })
        .collect();
    let mean = usable.iter().map(|u| u.1).sum::<f64>() / usable.len().max(1) as f64;
    let off = |level: f64| {
        usable
            .iter()
            .filter(move |(_, v, f)| (f - v).abs() > level * mean)
    };
    let n = usable.len().max(1) as f64;
    SceneFit {
        residual: est.residual,
        broad: off(BROAD_LEVEL).count() as f64 / n,
        local: off(LOCAL_LEVEL).count() as f64 / n,
        misfit_pixels: off(BROAD_LEVEL).map(|u| u.0).collect(),
        pixels: usable.len(),
    }
}
