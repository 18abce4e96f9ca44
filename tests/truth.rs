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
/// cells inside occluder cones traced, the sun's disk on its own directions) against an independent
/// sum that traces every one of 2¹⁸ cells and 48² directions over the disk (not the truth's own
/// 32²).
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
            let dirs: Vec<DVec3> = disk.disk_samples(48).collect();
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

/// Only one disk: no sky at all, so a point's light is the disk's visible part.
struct DiskOnly(relight::env::Sun);

impl Environment for DiskOnly {
    fn radiance(&self, _: DVec3) -> DVec3 {
        DVec3::ZERO
    }
    fn disks(&self) -> Vec<relight::env::Sun> {
        vec![self.0]
    }
}

/// The visible fraction of `disk` from `p` past the axis-aligned box `lo..hi`, on an `n × n`
/// Cartesian grid over the disk's tangent plane (none of relight's disk sampling or tracing):
/// each direction tested against the box by the slab method.
fn visible_fraction(disk: &relight::env::Sun, p: DVec3, lo: DVec3, hi: DVec3, n: u32) -> f64 {
    let up = if disk.direction.z.abs() < 0.9 {
        DVec3::Z
    } else {
        DVec3::X
    };
    let t1 = disk.direction.cross(up).normalize();
    let t2 = disk.direction.cross(t1);
    let r = disk.radius.tan();
    let (mut seen, mut all) = (0u64, 0u64);
    for i in 0..n {
        for j in 0..n {
            let a = r * (2.0 * (f64::from(i) + 0.5) / f64::from(n) - 1.0);
            let b = r * (2.0 * (f64::from(j) + 0.5) / f64::from(n) - 1.0);
            if a * a + b * b > r * r {
                continue;
            }
            let d = (disk.direction + t1 * a + t2 * b).normalize();
            let (mut t0, mut t9) = (0.0f64, f64::INFINITY);
            for k in 0..3 {
                let (o, v) = (p[k], d[k]);
                if v.abs() < 1e-15 {
                    if o < lo[k] || o > hi[k] {
                        t9 = -1.0;
                    }
                    continue;
                }
                let (ta, tb) = ((lo[k] - o) / v, (hi[k] - o) / v);
                t0 = t0.max(ta.min(tb));
                t9 = t9.min(ta.max(tb));
            }
            all += 1;
            if t0 > t9 {
                seen += 1;
            }
        }
    }
    seen as f64 / all as f64
}

/// The penumbra a disk casts past a box's vertical edges: the truth renderer's visible fraction
/// against an independent count on a 400 × 400 grid over the disk, on 241 floor points across
/// the post's shadow 45 cm behind it, for a lamp 2° in radius (its penumbra 3.6 cm wide) and the sun.
/// The truth's disk samples' staircase is the error: 8 × 8 directions left up to 0.070 of the
/// disk wrong in a penumbra (measured: 0.070 for the lamp, 0.060 for the sun), and the sun's
/// direction and radius searched in the shadows fitted that staircase; `DISK_SAMPLES` = 32 × 32
/// leaves 0.0135 / 0.0150. The bound is 1.7× the latter, under half the 8 × 8 error; the
/// reference grid's own error (its rim cells) is about 0.3 %.
#[test]
fn a_disk_behind_an_edge_casts_the_penumbra_of_its_visible_area() {
    let text = common::checker_with_post().text();
    let p = relight::config::Pipeline::from_str(&text, std::path::Path::new("post.toml"))
        .expect("checker with post");
    // The post (pipelines/shadows.toml: 12 × 12 × 60 cm at (-0.55, -0.35)), the fixture's one
    // proxy: its box from the scene's own triangles, so the check follows the file.
    assert_eq!(p.file.scene.proxy.len(), 1, "the fixture's proxies");
    let corners = &p.scene.proxies().mesh().positions;
    let (lo, hi) = corners.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), v| (lo.min(v.as_dvec3()), hi.max(v.as_dvec3())),
    );
    assert!(
        (hi - lo - DVec3::new(0.12, 0.12, 0.6)).abs().max_element() < 1e-6 && lo.z.abs() < 1e-6,
        "the post is no longer the 12 × 12 × 60 cm box on the floor these bounds were set for: \
         {lo} .. {hi}"
    );
    let centre = DVec3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.0);
    for radius_deg in [2.0f64, 0.265] {
        let disk = relight::env::Sun {
            direction: {
                let (e, a) = (30f64.to_radians(), 200f64.to_radians());
                DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
            },
            radius: radius_deg.to_radians(),
            radiance: DVec3::splat(1000.0),
        };
        let env = DiskOnly(disk);
        let q = Quadrature::new(&env, Domain::UpperHemisphere, 1024).unwrap();
        let free = q.unoccluded_ground().y * FRAC_1_PI;
        let h = DVec3::new(disk.direction.x, disk.direction.y, 0.0).normalize();
        let u = DVec3::new(-h.y, h.x, 0.0);
        let (mut worst, mut in_penumbra) = (0.0f64, 0);
        for k in 0..241 {
            let t = -0.12 + 0.24 * f64::from(k) / 240.0;
            let at = centre - h * 0.45 + u * t;
            let pt = common::ground_point(at.x, at.y);
            let got = q.shade(&p.scene, &pt, false).y / free;
            let want = visible_fraction(&disk, pt.ray_origin().as_dvec3(), lo, hi, 400);
            if want > 0.01 && want < 0.99 {
                in_penumbra += 1;
            }
            worst = worst.max((got - want).abs());
        }
        eprintln!(
            "disk {radius_deg}°: worst |truth − exact| {worst:.4} \
             ({in_penumbra} points in the penumbra)"
        );
        assert!(
            in_penumbra >= 6,
            "the scan crosses the penumbra: {in_penumbra} points in it"
        );
        assert!(
            worst < 0.025,
            "disk {radius_deg}°: worst |truth − exact| {worst}"
        );
    }
}
