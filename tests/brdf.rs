//! The glossy BRDF (`relight::scene::brdf`) against its physics: the GGX distribution's
//! normalization, the Smith masking identity, reciprocity and energy conservation — each by a
//! quadrature written here, not by the module's own algebra.

use glam::{DVec3, Vec3};
use relight::scene::{Specular, SpecularSpec, reflectance};
use std::f64::consts::{FRAC_PI_2, TAU};

fn lobe(roughness: f32, f0: f32, weight: f32) -> Specular {
    SpecularSpec {
        roughness,
        f0: [f0; 3],
        weight,
    }
    .build()
    .expect("in range")
}

fn dir(theta: f64, phi: f64) -> DVec3 {
    DVec3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

/// `∫ g(θ) sin θ dθ dφ` over the upper hemisphere on a midpoint grid in `s`, with `θ =
/// atan(α tan(πs/2))` so that the grid crowds where a lobe of roughness `α` is (the Jacobian is
/// applied here, not assumed).
fn hemisphere(alpha: f64, n_theta: usize, n_phi: usize, g: impl Fn(DVec3) -> f64) -> f64 {
    let mut sum = 0.0;
    for i in 0..n_theta {
        let s = (i as f64 + 0.5) / n_theta as f64;
        let t = (FRAC_PI_2 * s).tan();
        let theta = (alpha * t).atan();
        // dθ/ds = α (π/2) sec²(πs/2) / (1 + α² tan²(πs/2)).
        let dtheta = alpha * FRAC_PI_2 * (1.0 + t * t) / (1.0 + alpha * alpha * t * t);
        for j in 0..n_phi {
            let phi = TAU * (j as f64 + 0.5) / n_phi as f64;
            sum += g(dir(theta, phi)) * theta.sin() * dtheta;
        }
    }
    sum / n_theta as f64 * TAU / n_phi as f64
}

#[test]
fn ggx_distribution_is_normalized() {
    // ∫ D(h) (n·h) dω_h = 1: the projected microfacet area is the macro-surface's. The grid's
    // error on this smooth integrand is 2.5e-8 at 4096 steps; 1e-5 leaves 400× and still fails a
    // missing π (a factor 3) or α instead of α² (0.1 → 10×).
    for alpha in [0.05f32, 0.1, 0.3, 0.6, 1.0] {
        let s = lobe(alpha, 1.0, 1.0);
        let got = hemisphere(f64::from(alpha), 4096, 1, |h| s.distribution(h.z) * h.z);
        assert!((got - 1.0).abs() < 1e-5, "α {alpha}: ∫ D cos = {got}");
    }
}

#[test]
fn smith_masking_identity_holds() {
    // ∫ G₁(ωo) max(0, ωo·h) D(h) dω_h = n·ωo (the visible projected microfacet area equals the
    // macro-surface's projected area: Heitz 2014, eq. 2). Measured ≤ 4e-7 of cos θo at 1024 × 512;
    // bound 1e-5 (25×), which a G₁ off by 1 % anywhere fails.
    for alpha in [0.1f32, 0.4, 1.0] {
        let s = lobe(alpha, 1.0, 1.0);
        for theta_o in [0.0f64, 0.5, 1.0, 1.3] {
            let wo = dir(theta_o, 0.3);
            let g1 = s.masking(wo.z);
            let got = hemisphere(f64::from(alpha), 1024, 512, |h| {
                g1 * wo.dot(h).max(0.0) * s.distribution(h.z)
            });
            let want = wo.z;
            assert!(
                (got - want).abs() < 1e-5 * want,
                "α {alpha}, θo {theta_o}: {got} against {want}"
            );
        }
    }
}

#[test]
fn reflectance_is_reciprocal() {
    // f(ωi, ωo) = f(ωo, ωi): the formula is symmetric but for rounding (1e-12 relative).
    let s = lobe(0.2, 0.5, 0.7);
    let albedo = Vec3::new(0.6, 0.3, 0.2);
    let n = DVec3::Z;
    let mut checked = 0;
    for i in 0..12 {
        for j in 0..12 {
            let a = dir(0.12 * f64::from(i) + 0.01, 0.5 * f64::from(j));
            let b = dir(0.125 * f64::from(j) + 0.02, 2.0 + 0.3 * f64::from(i));
            let ab = reflectance(albedo, Some(&s), n, a, b);
            let ba = reflectance(albedo, Some(&s), n, b, a);
            assert!(
                (ab - ba).abs().max_element() <= 1e-12 * ab.abs().max_element().max(1e-30),
                "{a} {b}: {ab} against {ba}"
            );
            checked += usize::from(ab.max_element() > 0.0);
        }
    }
    assert!(checked > 100, "only {checked} pairs lit");
}

/// `∫ f(ωi, ωo) cos θi dωi` for each channel, on the hemisphere grid crowded at the mirror
/// direction's side only through `α` (the integrand is evaluated by `reflectance`).
fn albedo_of(s: &Specular, albedo: Vec3, theta_o: f64) -> DVec3 {
    let wo = dir(theta_o, 0.0);
    let a = f64::from(s.roughness).max(0.2);
    let mut out = DVec3::ZERO;
    for c in 0..3 {
        out[c] = hemisphere(a, 2048, 1024, |wi| {
            reflectance(albedo, Some(s), DVec3::Z, wi, wo)[c] * wi.z
        });
    }
    out
}

#[test]
fn reflectance_conserves_energy() {
    // With F₀ = 1 and w = 1 the lobe's directional albedo is 1 less what its facets shadow: at
    // most 1 (the largest measured is 0.988; 1.005 allows the grid's error on the sharpest lobe),
    // and at α = 0.1 seen head-on nearly all of it (measured 0.988; 0.97 fails a D mis-normalized
    // by 2 % or more). At α = 1, D = 1/π is uniform and a head-on view reflects below the horizon
    // every facet tilted past 45°: `∫_{θh<π/4} D cos θh dω_h = ½` bounds the albedo, and shadowing
    // lowers it further (measured 0.307).
    for alpha in [0.1f32, 0.3, 1.0] {
        let s = lobe(alpha, 1.0, 1.0);
        for theta_o in [0.0f64, 0.6, 1.2, 1.45] {
            let e = albedo_of(&s, Vec3::ZERO, theta_o).x;
            assert!(e <= 1.005, "α {alpha}, θo {theta_o}: albedo {e}");
            if alpha == 0.1 && theta_o == 0.0 {
                assert!(e >= 0.97, "α 0.1 head-on: {e}");
            }
            if alpha == 1.0 && theta_o == 0.0 {
                assert!(e < 0.5 && e > 0.25, "α 1 head-on: {e}");
            }
        }
    }
    // The mix: (1 − w)ρ + w E ≤ 1 with a white diffuse lobe, and equals ρ for w = 0.
    let white = Vec3::ONE;
    let mixed = albedo_of(&lobe(0.3, 1.0, 0.5), white, 0.7);
    assert!(mixed.max_element() <= 1.005, "{mixed}");
    assert!(mixed.min_element() > 0.9, "{mixed}");
    let diffuse = albedo_of(&lobe(0.3, 1.0, 0.0), Vec3::splat(0.5), 0.7);
    assert!(
        (diffuse - DVec3::splat(0.5)).abs().max_element() < 2e-3,
        "{diffuse}"
    );
    // Below the surface nothing is reflected.
    let s = lobe(0.3, 0.5, 0.5);
    let below = reflectance(white, Some(&s), DVec3::Z, dir(2.0, 0.0), dir(0.3, 0.0));
    assert_eq!(below, DVec3::ZERO);
    // Fresnel raises reflection towards grazing: F(0) = F₀, F(π/2) = 1.
    assert!((s.fresnel(1.0) - DVec3::splat(0.5)).abs().max_element() < 1e-12);
    assert!((s.fresnel(0.0) - DVec3::ONE).abs().max_element() < 1e-12);
}

#[test]
fn out_of_range_lobes_are_refused() {
    let bad = |roughness, f0, weight| {
        SpecularSpec {
            roughness,
            f0: [f0; 3],
            weight,
        }
        .build()
        .unwrap_err()
    };
    assert!(bad(0.01, 0.5, 0.5).contains("roughness"));
    assert!(bad(f32::NAN, 0.5, 0.5).contains("roughness"));
    assert!(bad(0.2, 1.5, 0.5).contains("f0"));
    assert!(bad(0.2, 0.5, -0.1).contains("weight"));
}
