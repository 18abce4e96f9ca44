//! The truth renderer's disks (sun, lamps): integrated apart from the sky grid, exactly enough to
//! score the fine light models against.

mod common;

use glam::{DVec3, Vec3};
use relight::dome::{Domain, Dome, DomeSpec};
use relight::env::{Environment, ProceduralSky};
use relight::eval::truth::Quadrature;
use std::f64::consts::FRAC_1_PI;

/// `∫_disk L max(0, n·ω) dω` for a disk wholly above the plane: the mean direction over a spherical
/// cap of radius `r` is its axis times `(1 + cos r)/2`.
fn disk_irradiance(d: &relight::env::Sun, n: DVec3) -> DVec3 {
    d.radiance * d.solid_angle() * (1.0 + d.radius.cos()) / 2.0 * n.dot(d.direction)
}

#[test]
fn lamps_light_the_open_floor_as_their_closed_form() {
    let p = common::small_demo();
    let env = ProceduralSky::parse("room:20").unwrap();
    let q = Quadrature::new(&env, Domain::UpperHemisphere, 16_384).unwrap();
    // Far from the stool nothing occludes: sky by a finer independent quadrature, lamps in closed form.
    let got = q.shade(&p.scene, &common::ground_point(40.0, -30.0), true);
    let fine = Dome::new(DomeSpec {
        cells: 1 << 18,
        domain: Domain::UpperHemisphere,
    })
    .unwrap();
    let omega = fine.partition().cell_solid_angle();
    let sky: DVec3 = fine
        .cells()
        .iter()
        .map(|c| {
            let d = c.bounds.centre();
            env.radiance_without_disks(d) * d.z * omega
        })
        .sum();
    let lamps: DVec3 = env
        .disks()
        .iter()
        .map(|d| disk_irradiance(d, DVec3::Z))
        .sum();
    let expected = (sky + lamps) * FRAC_1_PI;
    let rel = (got - expected).abs() / expected;
    assert!(
        rel.max_element() < 1e-3,
        "{got} vs {expected} (lamps {lamps})"
    );
    // The lamps dominate, as the room sky promises (about 10x the walls).
    assert!(lamps.y > 5.0 * sky.y, "lamps {lamps} vs walls {sky}");
}

#[test]
fn an_object_between_a_point_and_a_lamp_takes_the_whole_lamp() {
    let p = common::small_demo();
    let env = ProceduralSky::parse("room").unwrap();
    let q = Quadrature::new(&env, Domain::UpperHemisphere, 16_384).unwrap();
    let floor_lamp = env.disks()[1];
    // The point from which the ball's centre lies exactly towards the floor lamp (30° up): the
    // ball (radius 0.13 m, 1.1 m away: 6.7° across) covers the whole 3° lamp.
    let ball = DVec3::new(0.06, 0.03, 0.555);
    let t = ball.z / floor_lamp.direction.z;
    let at = ball - floor_lamp.direction * t;
    let pt = common::ground_point(at.x as f32, at.y as f32);
    let without = q.shade(&p.scene, &pt, false);
    let with = q.shade(&p.scene, &pt, true);
    let lamp = disk_irradiance(&floor_lamp, DVec3::Z) * FRAC_1_PI;
    let lost = without - with;
    // It loses the lamp, plus the little sky the object hides (walls ~0.06 over < 0.2 sr).
    assert!(
        lost.y >= 0.999 * lamp.y && lost.y <= lamp.y + 0.01 * FRAC_1_PI,
        "lost {lost} vs lamp {lamp}"
    );
}

/// A glossy point ([`relight::scene::brdf`]) where nothing occludes: the truth renderer's sum on
/// its 16 384-cell grid against an independent sum of `L f cos ΔΩ` on 2¹⁸ cells, for a view
/// near the normal and one towards grazing (the lobe then sits near the horizon's step).
#[test]
fn a_glossy_point_reflects_the_sky_through_its_brdf() {
    let p = common::small_demo();
    let env = ProceduralSky::parse("sunny:40:60").unwrap();
    let env = relight::env::WithoutDisks(&env);
    let q = Quadrature::new(&env, Domain::UpperHemisphere, 16_384).unwrap();
    let lobe = relight::scene::SpecularSpec {
        roughness: 0.2,
        f0: [0.9, 0.6, 0.3],
        weight: 0.8,
    }
    .build()
    .unwrap();
    let mut point = common::ground_point(40.0, -30.0);
    point.albedo = Vec3::new(0.5, 0.4, 0.3);
    point.specular = Some(lobe);
    let fine = Dome::new(DomeSpec {
        cells: 1 << 18,
        domain: Domain::UpperHemisphere,
    })
    .unwrap();
    let omega = fine.partition().cell_solid_angle();
    for theta in [0.3f64, 1.1] {
        let wo = DVec3::new(theta.sin() * 0.6, theta.sin() * 0.8, theta.cos());
        let got = q.shade_glossy(&p.scene, &point, wo, true);
        let want: DVec3 = fine
            .cells()
            .iter()
            .map(|c| {
                let d = c.bounds.centre();
                env.radiance(d)
                    * relight::scene::reflectance(point.albedo, Some(&lobe), DVec3::Z, d, wo)
                    * d.z
                    * omega
            })
            .sum();
        let rel = ((got - want).abs() / want).max_element();
        eprintln!("θo {theta}: {got} against {want} ({rel:.2e})");
        // Measured 0.98e-4 and 1.2e-4 (the grid's 1.6° cells on a 0.2-roughness lobe); bound 8×.
        // Shading by ρ/π alone is off by the lobe's share, tens of percent.
        assert!(rel < 1e-3, "θo {theta}: {got} vs {want}");
    }
}

/// A glossy point that the stool shades, under a sun: the truth renderer's glossy sum (its grid
/// cells inside occluder cones traced, the sun's disk on its own directions) against an
/// independent sum that traces every one of 2¹⁸ cells and 32² directions over the disk.
#[test]
fn a_shaded_glossy_point_under_the_sun_matches_an_independent_sum() {
    let p = common::small_demo();
    let env = ProceduralSky::parse("sunny:40:60").unwrap();
    let q = Quadrature::new(&env, Domain::UpperHemisphere, 16_384).unwrap();
    let lobe = relight::scene::SpecularSpec {
        roughness: 0.3,
        f0: [0.9, 0.6, 0.3],
        weight: 0.7,
    }
    .build()
    .unwrap();
    let fine = Dome::new(DomeSpec {
        cells: 1 << 18,
        domain: Domain::UpperHemisphere,
    })
    .unwrap();
    let omega = fine.partition().cell_solid_angle();
    // Points under and beside the seat, seen from the camera's side.
    for (x, y) in [(0.05f32, 0.05f32), (-0.3, 0.25)] {
        let mut point = common::ground_point(x, y);
        point.albedo = Vec3::new(0.5, 0.4, 0.3);
        point.specular = Some(lobe);
        let wo = (p.camera.position - point.position.as_dvec3()).normalize();
        let origin = point.ray_origin();
        let hidden = |d: DVec3| {
            p.scene.blocked_by_real(origin, d.as_vec3())
                || p.scene.blocked_by_object(origin, d.as_vec3())
        };
        let f = |d: DVec3| relight::scene::reflectance(point.albedo, Some(&lobe), DVec3::Z, d, wo);
        let sky: DVec3 = fine
            .cells()
            .iter()
            .map(|c| {
                let d = c.bounds.centre();
                if hidden(d) {
                    DVec3::ZERO
                } else {
                    env.radiance_without_disks(d) * f(d) * d.z * omega
                }
            })
            .sum();
        let mut disks = DVec3::ZERO;
        for disk in env.disks() {
            let dirs: Vec<DVec3> = disk.disk_samples(32).collect();
            let w = disk.radiance * (disk.solid_angle() / dirs.len() as f64);
            for d in dirs {
                if d.z > 0.0 && !hidden(d) {
                    disks += w * f(d) * d.z;
                }
            }
        }
        let want = sky + disks;
        let got = q.shade_glossy(&p.scene, &point, wo, true);
        let rel = ((got - want).abs() / want).max_element();
        eprintln!("({x}, {y}): {got} against {want} (sky {sky}, sun {disks}): {rel:.2e}");
        // Measured 5.0e-4 under the seat (the sun hidden, the seat's edge across 1.6° grid
        // cells) and 1.7e-5 beside it (the sun seen); bound 4× the worse. Missing the hidden sun
        // would be off 4×, shading the lobe by ρ/π tens of percent.
        assert!(rel < 2e-3, "({x}, {y}): {got} vs {want}");
    }
}
