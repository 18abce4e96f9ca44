//! Glossy reflectance: a Lambertian lobe mixed with a GGX microfacet lobe (Walter et al. 2007,
//! "Microfacet models for refraction through rough surfaces"), for object parts whose appearance
//! needs more harmonics than a diffuse one (paper §4).
//!
//! ```text
//! f(ωi, ωo) = (1 − w) ρ/π  +  w · D(h) G₂(ωi, ωo) F(ωi·h) / (4 (n·ωi)(n·ωo)),   h = (ωi + ωo)/|ωi + ωo|
//! D(h)      = α² / (π ((n·h)² (α² − 1) + 1)²)                       GGX (Trowbridge–Reitz)
//! Λ(ω)      = (√(1 + α² tan²θ) − 1) / 2,   G₁ = 1/(1 + Λ),   G₂ = 1/(1 + Λ(ωi) + Λ(ωo))   Smith, height-correlated
//! F(c)      = F₀ + (1 − F₀)(1 − c)⁵                                 Schlick
//! ```
//!
//! Both lobes are symmetric in `ωi ↔ ωo` (reciprocity), and each reflects at most what it receives
//! (`∫ f cos θi dωi ≤ 1`: `ρ ≤ 1`, and a single-scattering microfacet lobe with `F ≤ 1` loses what
//! its facets shadow), so their convex mix with weight `w` conserves energy. `tests/brdf.rs` checks
//! both, `D`'s normalization `∫ D (n·h) dω = 1` and the Smith masking identity
//! `∫ G₁(ωo, h) max(0, ωo·h) D(h) dω_h = n·ωo` by quadrature.

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_1_PI;

/// Smallest GGX roughness accepted: narrower lobes need more quadrature cells than the truth
/// renderer's 65 536 (0.56° apart) to integrate.
pub const MIN_ROUGHNESS: f32 = 0.05;

/// A glossy lobe as written in the pipeline file: `specular = { roughness = 0.2, f0 = [0.9, 0.9,
/// 0.9], weight = 0.5 }` on a `[[scene.object]]` part.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecularSpec {
    /// GGX roughness `α` (the square of "perceptual" roughness), in `[0.05, 1]`.
    pub roughness: f32,
    /// Reflectance at normal incidence `F₀`, linear RGB in `[0, 1]` (about 0.04 for plastics and
    /// paint, 0.5–1 for metals).
    pub f0: [f32; 3],
    /// The glossy lobe's share `w` in `[0, 1]`; the diffuse lobe gets `1 − w` of the albedo.
    pub weight: f32,
}

/// A glossy lobe, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Specular {
    /// GGX `α`.
    pub roughness: f32,
    /// `F₀`.
    pub f0: Vec3,
    /// `w`.
    pub weight: f32,
}

impl SpecularSpec {
    /// Check the ranges.
    ///
    /// # Errors
    /// What is out of range, with the value and the range.
    pub fn build(&self) -> Result<Specular, String> {
        if !(self.roughness.is_finite() && (MIN_ROUGHNESS..=1.0).contains(&self.roughness)) {
            return Err(format!(
                "specular.roughness must be within [{MIN_ROUGHNESS}, 1], got {}",
                self.roughness
            ));
        }
        if !self
            .f0
            .iter()
            .all(|c| c.is_finite() && (0.0..=1.0).contains(c))
        {
            return Err(format!(
                "specular.f0 must be within [0, 1], got {:?}",
                self.f0
            ));
        }
        if !(self.weight.is_finite() && (0.0..=1.0).contains(&self.weight)) {
            return Err(format!(
                "specular.weight must be within [0, 1], got {}",
                self.weight
            ));
        }
        Ok(Specular {
            roughness: self.roughness,
            f0: Vec3::from(self.f0),
            weight: self.weight,
        })
    }
}

impl Specular {
    /// GGX `D(h)` for `c = n·h`.
    pub fn distribution(&self, c: f64) -> f64 {
        if c <= 0.0 {
            return 0.0;
        }
        let a2 = f64::from(self.roughness).powi(2);
        let t = c * c * (a2 - 1.0) + 1.0;
        a2 * FRAC_1_PI / (t * t)
    }

    /// Smith's `Λ(ω)` for `c = n·ω > 0`.
    pub fn lambda(&self, c: f64) -> f64 {
        let a2 = f64::from(self.roughness).powi(2);
        let tan2 = ((1.0 - c * c) / (c * c)).max(0.0);
        ((1.0 + a2 * tan2).sqrt() - 1.0) * 0.5
    }

    /// Smith's masking `G₁(ω)` for `c = n·ω > 0`.
    pub fn masking(&self, c: f64) -> f64 {
        1.0 / (1.0 + self.lambda(c))
    }

    /// Schlick's Fresnel term at `c = ωi·h`.
    pub fn fresnel(&self, c: f64) -> DVec3 {
        let f0 = self.f0.as_dvec3();
        f0 + (DVec3::ONE - f0) * (1.0 - c.clamp(0.0, 1.0)).powi(5)
    }

    /// The microfacet lobe alone, `D G₂ F / (4 (n·ωi)(n·ωo))` (without `w`); zero unless both
    /// directions are above the surface. All unit vectors.
    pub fn lobe(&self, n: DVec3, wi: DVec3, wo: DVec3) -> DVec3 {
        let (ci, co) = (n.dot(wi), n.dot(wo));
        if ci <= 0.0 || co <= 0.0 {
            return DVec3::ZERO;
        }
        let h = (wi + wo).normalize_or_zero();
        if h == DVec3::ZERO {
            return DVec3::ZERO;
        }
        let g2 = 1.0 / (1.0 + self.lambda(ci) + self.lambda(co));
        self.fresnel(wi.dot(h)) * (self.distribution(n.dot(h)) * g2 / (4.0 * ci * co))
    }
}

/// The whole BRDF `f(ωi, ωo)` of a surface with albedo `albedo` and optional glossy lobe: `ρ/π`
/// for a Lambertian one; 0 for light from below the surface (the microfacet lobe also needs `wo`
/// above it). Unit vectors; `wo` towards the viewer, `wi` towards the light.
pub fn reflectance(
    albedo: Vec3,
    specular: Option<&Specular>,
    n: DVec3,
    wi: DVec3,
    wo: DVec3,
) -> DVec3 {
    // Light from below the surface: nothing reflected, by either lobe. The diffuse lobe does not
    // look at `wo` (as the truth renderer's Lambertian shading does not: a shading normal may
    // turn slightly away from the viewer at a silhouette); the microfacet lobe needs both above.
    if n.dot(wi) <= 0.0 {
        return DVec3::ZERO;
    }
    let diffuse = albedo.as_dvec3() * FRAC_1_PI;
    match specular {
        None => diffuse,
        Some(s) => {
            let w = f64::from(s.weight);
            diffuse * (1.0 - w) + s.lobe(n, wi, wo) * w
        }
    }
}
