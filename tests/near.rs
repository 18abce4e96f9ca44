//! Near light (issue 30, paper §2.1): area sources at a finite distance. Their exact unoccluded
//! integral (Lambert's contour formula), the bake's sampled transport and the truth renderer's
//! subdivided one are checked against physics, not against each other alone: the coaxial disk's
//! form factor, the inverse-square law, reciprocity, the power a Lambertian emitter sends onto a
//! plane, and the shadow a post casts under a small lamp where similar triangles put it. Then a
//! lamp's frames behind the blend and composite, against the truth renderer, beside the distant
//! model of the same lamp (a disk at infinity).

mod common;

use glam::{DVec3, Vec3};
use relight::config::Pipeline;
use relight::demo::small_shadows_text;
use relight::env::Dark;
use relight::eval::truth::Quadrature;
use relight::near::{Patch, projected_solid_angle};
use relight::scene::{Scene, SurfacePoint};
use std::f64::consts::{PI, TAU};
use std::path::Path;

/// The small shadows scene: the grey floor, the real post (12 × 12 × 60 cm at (−0.55, −0.35)), the
/// virtual stool at the origin.
fn shadows_scene() -> Scene {
    Pipeline::from_str(&small_shadows_text(), Path::new("tests/near.toml"))
        .unwrap()
        .scene
}

/// The truth renderer lit by `patches` alone, each on `4^levels` exact sub-triangles.
fn near_truth(patches: &[Patch], levels: u32) -> Quadrature {
    Quadrature::new(&Dark, relight::dome::Domain::UpperHemisphere, 64)
        .unwrap()
        .with_near(patches, levels)
}

/// A square lamp of side `s` centred on `c`, facing down (two triangles).
fn square_lamp(c: DVec3, s: f64, radiance: f64) -> [Patch; 2] {
    let h = s / 2.0;
    let (a, b, d, e) = (
        c + DVec3::new(-h, -h, 0.0),
        c + DVec3::new(h, -h, 0.0),
        c + DVec3::new(h, h, 0.0),
        c + DVec3::new(-h, h, 0.0),
    );
    Patch::quad(a, b, d, e, DVec3::splat(radiance))
}

/// `∫ cos_p |cos_q| / r² dA` over `patch` by a `k × k` midpoint rule on the patch's own area
/// parametrization: a direct area integral, independent of the contour formula.
fn area_integral(p: DVec3, n: DVec3, patch: &Patch, k: u32) -> f64 {
    let nq = patch.normal();
    let w = patch.area() / f64::from(k * k);
    let mut sum = 0.0;
    for i in 0..k {
        for j in 0..k {
            let q = patch.point_at(
                (f64::from(i) + 0.5) / f64::from(k),
                (f64::from(j) + 0.5) / f64::from(k),
            );
            let to = q - p;
            let r2 = to.length_squared();
            let d = to / r2.sqrt();
            sum += n.dot(d).max(0.0) * nq.dot(d).abs() / r2 * w;
        }
    }
    sum
}

#[test]
fn the_contour_formula_is_the_coaxial_disk_form_factor() {
    // A disk of radius R at height h over the point, parallel: ∫ cos dω = π R² / (h² + R²). An
    // inscribed regular N-gon has less area by the factor sin(2π/N)/(2π/N) and its form factor
    // less by about the same (≤ 1.3·10⁻⁵ at N = 720); the bound is 4× that.
    let n = 720;
    for (radius, h) in [(0.2, 1.5), (1.0, 1.0), (3.0, 0.5)] {
        let corners: Vec<DVec3> = (0..n)
            .map(|i| {
                let a = TAU * f64::from(i) / f64::from(n);
                DVec3::new(radius * a.cos(), radius * a.sin(), h)
            })
            .collect();
        let got = projected_solid_angle(DVec3::ZERO, DVec3::Z, &corners);
        let want = PI * radius * radius / (h * h + radius * radius);
        let rel = (got - want).abs() / want;
        eprintln!("disk R {radius} h {h}: relative error {rel:e}");
        assert!(rel < 5.2e-5, "R {radius}, h {h}: {got} vs {want} ({rel:e})");
    }
}

#[test]
fn a_small_far_patch_follows_the_inverse_square_law() {
    // A 1 cm triangle 2 m away, tilted at both ends: L A cos θ cos θ' / r², up to terms of order
    // (size / r)² = 2.5·10⁻⁵; the bound is 4× that.
    let p = DVec3::new(0.1, -0.2, 0.0);
    let n = DVec3::new(0.3, 0.1, 1.0).normalize();
    let c = p + DVec3::new(0.7, 0.4, 1.8).normalize() * 2.0;
    let (u, v) = (DVec3::new(0.01, 0.0, 0.002), DVec3::new(0.0, 0.01, -0.004));
    let patch = Patch::new(
        c - (u + v) / 3.0,
        c + u - (u + v) / 3.0,
        c + v - (u + v) / 3.0,
        DVec3::ONE,
    );
    let to = patch.centroid() - p;
    let (r, d) = (to.length(), to.normalize());
    let want = patch.area() * n.dot(d) * patch.normal().dot(d).abs() / (r * r);
    let got = projected_solid_angle(p, n, &patch.corners);
    let rel = (got - want).abs() / want;
    eprintln!("inverse square: relative error {rel:e}");
    assert!(rel < 1e-4, "{got} vs {want} ({rel:e})");
}

#[test]
fn the_contour_formula_equals_the_area_integral_across_the_horizon() {
    // Patches near, far, tilted, and one that crosses the point's tangent plane (clipped to it):
    // the area integral on 400² points agrees to its own midpoint error (measured ≤ 6.0·10⁻⁶ of
    // the value on these; the bound 5× that). The patch below the horizon gives exactly 0.
    let p = DVec3::ZERO;
    let n = DVec3::Z;
    let cases = [
        Patch::new(
            DVec3::new(-0.5, 0.3, 1.0),
            DVec3::new(0.4, 0.2, 1.2),
            DVec3::new(0.0, 0.9, 0.8),
            DVec3::ONE,
        ),
        Patch::new(
            DVec3::new(2.0, 0.0, 0.5),
            DVec3::new(2.0, 1.0, 0.5),
            DVec3::new(2.5, 0.5, 1.5),
            DVec3::ONE,
        ),
        // Crosses z = 0: a wall beside the point.
        Patch::new(
            DVec3::new(1.0, -1.0, -0.5),
            DVec3::new(1.0, 1.0, -0.5),
            DVec3::new(1.0, 0.0, 1.5),
            DVec3::ONE,
        ),
    ];
    for patch in &cases {
        let got = projected_solid_angle(p, n, &patch.corners);
        let want = area_integral(p, n, patch, 400);
        let rel = (got - want).abs() / want;
        eprintln!("area integral: relative error {rel:e}");
        assert!(rel < 3e-5, "{patch:?}: {got} vs {want} ({rel:e})");
    }
    let below = Patch::new(
        DVec3::new(0.0, 0.0, -0.1),
        DVec3::new(1.0, 0.0, -0.2),
        DVec3::new(0.0, 1.0, -0.3),
        DVec3::ONE,
    );
    assert_eq!(projected_solid_angle(p, n, &below.corners), 0.0);
}

#[test]
fn the_exchange_between_two_patches_is_reciprocal() {
    // A_a F_ab = A_b F_ba: the light patch a sends onto b (the irradiance from a, integrated over
    // b's area) equals what b sends onto a, for any two patches. Each side integrates the contour
    // formula on 64² points of the receiving patch (midpoint rule: the two sides' errors differ,
    // measured 5.1·10⁻⁵ relative; the bound 2× that, where swapping the roles of `p` and the
    // corners, a wrong sign of one edge's term or a missing clip is off by far more).
    let a = Patch::new(
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 0.6, 0.0),
        DVec3::ONE,
    );
    let b = Patch::new(
        DVec3::new(0.2, -0.3, 0.7),
        DVec3::new(1.1, 0.4, 1.2),
        DVec3::new(-0.2, 0.5, 0.9),
        DVec3::ONE,
    );
    let received = |from: &Patch, on: &Patch| {
        // The receiving side's normal faces the emitter (both emit and receive from both faces).
        let mut nr = on.normal();
        if nr.dot(from.centroid() - on.centroid()) < 0.0 {
            nr = -nr;
        }
        let k = 64;
        let w = on.area() / f64::from(k * k);
        let mut sum = 0.0;
        for i in 0..k {
            for j in 0..k {
                let x = on.point_at(
                    (f64::from(i) + 0.5) / f64::from(k),
                    (f64::from(j) + 0.5) / f64::from(k),
                );
                sum += projected_solid_angle(x, nr, &from.corners) * w;
            }
        }
        sum
    };
    let (ab, ba) = (received(&a, &b), received(&b, &a));
    let rel = (ab - ba).abs() / ab;
    eprintln!("reciprocity: a→b {ab}, relative difference {rel:e}");
    assert!(ab > 0.01, "the patches see each other: {ab}");
    assert!(rel < 1e-4, "a→b {ab} vs b→a {ba} ({rel:e})");
}

#[test]
fn the_bake_estimate_delivers_a_lamps_power_to_the_floor() {
    // A small lamp (4 cm square) 1 m over open floor far from the post and the stool, facing down:
    // a Lambertian emitter of radiance L and area A sends π L A downwards, and the fraction
    // R² / (h² + R²) of it lands inside the coaxial disk of radius R on the floor. The bake's
    // transport T = (1/π) ∫ cos cos / r² dA, times π L, integrated over the disk (polar midpoint
    // rule, 300 rings × 720 sectors) gives that power back; measured 2.6·10⁻⁵ off (the polar
    // rule's and the stratified estimate's error at 4² samples a point), the bound 4× that.
    let scene = shadows_scene();
    let centre = DVec3::new(6.0, 6.0, 1.0);
    let lamp = square_lamp(centre, 0.04, 1.0);
    let (rings, sectors, radius) = (300u32, 720u32, 3.0);
    let mut power = 0.0;
    for i in 0..rings {
        let (r0, r1) = (
            radius * f64::from(i) / f64::from(rings),
            radius * f64::from(i + 1) / f64::from(rings),
        );
        let r = 0.5 * (r0 + r1);
        let area = PI * (r1 * r1 - r0 * r0) / f64::from(sectors);
        for k in 0..sectors {
            let a = TAU * (f64::from(k) + 0.5) / f64::from(sectors);
            let g = common::ground_point(centre.x + r * a.cos(), centre.y + r * a.sin());
            let t: f64 = lamp
                .iter()
                .map(|p| {
                    p.transport(&scene, &g, 4, (7, u64::from(i * sectors + k)), false)
                        .without_object
                })
                .sum();
            power += PI * t * area;
        }
    }
    let a: f64 = lamp.iter().map(Patch::area).sum();
    let want = PI * a * radius * radius / (1.0 + radius * radius);
    let rel = (power - want).abs() / want;
    eprintln!("power on the disk: relative error {rel:e}");
    assert!(rel < 1e-4, "power on the disk {power} vs {want} ({rel:e})");
}

#[test]
fn a_post_hides_a_small_lamp_where_similar_triangles_say() {
    // A 2 cm lamp 1.2 m up, beside the post (12 × 12 × 60 cm centred at (−0.55, −0.35, 0.3)). The
    // floor point on the line from the lamp through the post's centre is in its umbra: both the
    // bake's estimate and the truth renderer give 0 there. 25 cm sideways of it the lamp is in
    // full view: both give the exact unoccluded integral (the truth renderer's exactly, the bake's
    // to its stratified estimate's error: measured 5.0·10⁻⁵ relative at 4² samples of a 2 cm lamp
    // 1.4 m away, the same every run (the jitter is a hash of the seed); the bound 2× that).
    let scene = shadows_scene();
    let light = DVec3::new(-0.1, -0.6, 1.2);
    let lamp = square_lamp(light, 0.02, 5.0);
    let post = DVec3::new(-0.55, -0.35, 0.3);
    let umbra = light + (post - light) * (light.z / (light.z - post.z));
    let q = near_truth(&lamp, 4);
    let bake = |g: &SurfacePoint| -> f64 {
        lamp.iter()
            .map(|p| p.transport(&scene, g, 4, (1, 2), true).without_object * 5.0)
            .sum()
    };
    let shadowed = common::ground_point(umbra.x, umbra.y);
    assert_eq!(
        bake(&shadowed),
        0.0,
        "the bake's estimate in the umbra at {umbra}"
    );
    assert_eq!(
        q.shade(&scene, &shadowed, false).y,
        0.0,
        "the truth in the umbra at {umbra}"
    );
    // Sideways, across the shadow's line.
    let across = (post - light).cross(DVec3::Z).normalize() * 0.25;
    let lit = common::ground_point(umbra.x + across.x, umbra.y + across.y);
    let exact: f64 = lamp
        .iter()
        .map(|p| p.unoccluded_transport(lit.ray_origin().as_dvec3(), DVec3::Z) * 5.0)
        .sum();
    let truth = q.shade(&scene, &lit, false).y;
    assert!(
        (truth - exact).abs() <= 1e-12 * exact,
        "truth {truth} vs exact {exact}"
    );
    let rel = (bake(&lit) - exact).abs() / exact;
    eprintln!("lit point: bake relative error {rel:e}, truth {truth} exact {exact}");
    assert!(rel < 1e-4, "bake {} vs exact {exact} ({rel:e})", bake(&lit));
    // And the inverse-square law there: L A cos θ cos θ' / (π r²) for the 2 cm lamp 1.4 m away
    // (its size's second-order term, (0.02 / 1.4)² = 2·10⁻⁴, sets the bound 10⁻³; measured
    // 6.4·10⁻⁵).
    let to = light - lit.position.as_dvec3();
    let r = to.length();
    let cos = to.z / r;
    let inverse_square = 5.0 * 0.02 * 0.02 * cos * cos / (PI * r * r);
    eprintln!(
        "inverse square at the lit point: {:e}",
        (exact - inverse_square).abs() / exact
    );
    assert!(
        (exact - inverse_square).abs() < 1e-3 * exact,
        "{exact} vs {inverse_square}"
    );
}

#[test]
fn a_lamp_between_the_point_and_the_post_is_not_hidden_by_it() {
    // A 2 cm lamp 30 cm up, 25 cm from the post's centre; a floor point on the other side. The
    // segment from the point to the lamp is clear, but the ray goes on into the post (at about
    // 41 cm up): visibility of a near source stops at the source. Both estimators give the exact
    // unoccluded value (the bake's to 2× its stratified error at this point, measured 8.1·10⁻⁴ at
    // 4² samples of a lamp 58 cm away; one sample wrongly hidden would be 1/16 off).
    let scene = shadows_scene();
    let light = DVec3::new(-0.30, -0.35, 0.3);
    let lamp = square_lamp(light, 0.02, 1.0);
    let g = common::ground_point(0.2, -0.35);
    let o = g.ray_origin();
    let beyond = (light - o.as_dvec3()).normalize().as_vec3();
    assert!(
        scene.blocked_by_real(o, beyond),
        "the ray beyond the lamp meets the post"
    );
    let exact: f64 = lamp
        .iter()
        .map(|p| p.unoccluded_transport(o.as_dvec3(), DVec3::Z))
        .sum();
    let bake: f64 = lamp
        .iter()
        .map(|p| p.transport(&scene, &g, 4, (1, 9), true).with_object)
        .sum();
    let q = near_truth(&lamp, 4);
    let truth = q.shade(&scene, &g, true).y;
    eprintln!(
        "lamp before the post: bake {:e}, truth {:e} relative",
        (bake - exact).abs() / exact,
        (truth - exact).abs() / exact
    );
    assert!(exact > 0.0);
    assert!(
        (truth - exact).abs() <= 1e-12 * exact,
        "truth {truth} vs {exact}"
    );
    assert!(
        (bake - exact).abs() < 1.7e-3 * exact,
        "bake {bake} vs {exact}"
    );
}

#[test]
fn the_bake_and_the_truth_agree_in_a_lamps_penumbra() {
    // A 40 cm lamp 1.2 m up casts a wide penumbra of the post. Along a line across it the two
    // estimators — the bake's 16² stratified samples, the truth's 4⁵ sub-triangles each exact
    // and shadowed by its centroid — agree to their resolution: measured 1.46 % of the unshadowed
    // value at the worst point, 0.50 % on average (the bound: 2× each). 31 of the 41 points are
    // partly lit (the line does cross the penumbra), and the virtual object only takes light away
    // (T° ≤ Tˢ).
    let scene = shadows_scene();
    let light = DVec3::new(-0.1, -0.6, 1.2);
    let lamp = square_lamp(light, 0.4, 1.0);
    let post = DVec3::new(-0.55, -0.35, 0.55);
    let centre = light + (post - light) * (light.z / (light.z - post.z));
    let q = near_truth(&lamp, 5);
    let across = (post - light).cross(DVec3::Z).normalize();
    let (mut worst, mut mean, mut partial) = (0.0f64, 0.0, 0);
    let steps = 41;
    for s in 0..steps {
        let x = -0.4 + 0.8 * f64::from(s) / f64::from(steps - 1);
        let g = common::ground_point(centre.x + across.x * x, centre.y + across.y * x);
        let (mut with, mut without) = (0.0, 0.0);
        for (i, p) in lamp.iter().enumerate() {
            let t = p.transport(&scene, &g, 16, (3, (s * 2 + i as u32).into()), true);
            with += t.with_object;
            without += t.without_object;
        }
        assert!(with <= without, "T° ≤ Tˢ at {x}");
        let full: f64 = lamp
            .iter()
            .map(|p| p.unoccluded_transport(g.ray_origin().as_dvec3(), DVec3::Z))
            .sum();
        let truth = q.shade(&scene, &g, false).y;
        let err = (without - truth).abs() / full;
        worst = worst.max(err);
        mean += err / f64::from(steps);
        if truth > 0.05 * full && truth < 0.95 * full {
            partial += 1;
        }
    }
    eprintln!("penumbra: worst {worst:e}, mean {mean:e}, {partial} points partly lit");
    assert!(
        partial >= 5,
        "the line crosses the penumbra: {partial} points partly lit"
    );
    assert!(worst < 0.03 && mean < 0.01, "worst {worst}, mean {mean}");
}

#[test]
fn a_lamps_frames_beside_the_blend_match_the_truth_where_a_distant_disk_does_not() {
    // The small shadows scene (160×120) under one 30 cm lamp 1.3 m up and nothing else: the
    // truth renderer's images (the lamp on 4⁴ exact sub-triangles) against the bundle's blend
    // with the dome dark and the lamp's frames added (`NearFrames`, 8² samples a pixel), and
    // against the distant model of the same lamp: a disk at infinity in the lamp's direction
    // from the stool, of the lamp's solid angle there and its radiance (`SunFrames`, what the
    // bundle could hold until now). Measured: near 0.25 % / 1.78 % (object / shadow ratio),
    // distant 34.3 % / 97.8 % (its shadow falls where a lamp at infinity would put it). The near
    // errors are the two estimators' resolution, not a bias: at 16² samples and 4⁶ sub-triangles
    // they fall to 0.09 % / 0.69 %. The bounds: the near frames' errors 2× what was measured at
    // 8² / 4⁴, and the distant model at least 3× worse in both (the goal for the radiance
    // map over it).
    let p = Pipeline::from_str(&small_shadows_text(), Path::new("tests/near.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "near.bundle");
    let light = DVec3::new(0.3, -0.5, 1.3);
    let radiance = 6.0;
    let lamp = square_lamp(light, 0.3, radiance);
    let q = near_truth(&lamp, 4);
    let truth = relight::eval::truth::render_with(&p.camera, &p.scene, &q, &|_| {});
    let dark = vec![Vec3::ZERO; bundle.sources()];
    let mut near = common::blend_all(&bundle, &dark);
    for (k, patch) in lamp.iter().enumerate() {
        relight::near::NearFrames::render(&p.camera, &p.scene, &bundle, patch, 8, k as u64)
            .add_to(Vec3::splat(radiance as f32), &mut near);
    }
    let near = relight::eval::accuracy::accuracy(&bundle, &near, &truth);
    // The distant model: seen from the stool's seat, the lamp's direction and solid angle.
    let seat = DVec3::new(0.0, 0.0, 0.4);
    let to = light - seat;
    let solid_angle = 0.3 * 0.3 * (to.z / to.length()) / to.length_squared();
    let disk = relight::env::Sun {
        direction: to.normalize(),
        radius: (1.0 - solid_angle / TAU).acos(),
        radiance: DVec3::splat(radiance),
    };
    let mut distant = common::blend_all(&bundle, &dark);
    relight::sun::SunFrames::render(&p.camera, &p.scene, &bundle, &disk, 8)
        .add_to(Vec3::splat(radiance as f32), &mut distant);
    let distant = relight::eval::accuracy::accuracy(&bundle, &distant, &truth);
    eprintln!(
        "one near lamp: near frames {:.2} % / {:.2} %, distant disk {:.2} % / {:.2} % (object / shadow ratio)",
        100.0 * near.rel_rmse_object,
        100.0 * near.rel_rmse_shadow,
        100.0 * distant.rel_rmse_object,
        100.0 * distant.rel_rmse_shadow
    );
    assert!(
        near.rel_rmse_object < 0.005 && near.rel_rmse_shadow < 0.036,
        "{near:?}"
    );
    assert!(
        distant.rel_rmse_object > 3.0 * near.rel_rmse_object
            && distant.rel_rmse_shadow > 3.0 * near.rel_rmse_shadow,
        "near {near:?}, distant {distant:?}"
    );
}
