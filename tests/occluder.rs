//! The per-part shadow-ray shortcut (`relight::scene::occluder`) against the part's triangles.
//!
//! Every ray's answer must equal the triangles' (the BVH alone): rays from all around, rays from
//! points just off the surface (as the bake casts them), and rays aimed at the surface's own
//! vertices and edges ± a hair, where the inner and outer solids meet the margin. A broken solid
//! (a sign, a plane, a radius) fails on thousands of these.

mod common;

use glam::{Mat3, Vec3};
use relight::rng::{hash4, unit_pair};
use relight::scene::{Mesh, PartOccluder, RAY_EPSILON, cuboid, cylinder, sphere, torus};

fn placed(mut m: Mesh, rot_deg: [f32; 3], at: Vec3) -> Mesh {
    let [x, y, z] = rot_deg.map(f32::to_radians);
    m.transform(
        Vec3::ONE,
        Mat3::from_rotation_z(z) * Mat3::from_rotation_y(y) * Mat3::from_rotation_x(x),
        at,
    );
    m
}

fn unit(u: (f64, f64)) -> Vec3 {
    let z = 2.0 * u.0 - 1.0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f64::consts::TAU * u.1;
    Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)
}

/// Rays around, off and grazing `m`; returns (rays, settled without the triangles).
fn check(name: &str, m: &Mesh, expect: &str) -> (usize, usize) {
    let occ = PartOccluder::new(&m.positions, &m.triangles, m.torus).expect("triangles");
    assert_eq!(occ.shortcut(), expect, "{name}: shortcut");
    let (lo, hi) = m.positions.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(a, b), p| (a.min(*p), b.max(*p)),
    );
    let (centre, size) = (0.5 * (lo + hi), (hi - lo).max_element());
    let (mut rays, mut settled, mut blocked) = (0, 0, 0);
    let mut one = |o: Vec3, d: Vec3| {
        let fast = occ.occludes(o, d);
        let truth = occ.occludes_by_triangles(o, d);
        assert_eq!(fast, truth, "{name}: ray from {o:?} along {d:?}");
        // The bake's form: the test prepared for the ray's origin.
        let prepared = occ.from_origin(o).occludes(d);
        assert_eq!(
            prepared, truth,
            "{name}: prepared, ray from {o:?} along {d:?}"
        );
        if let Some(s) = occ.settled(o, d) {
            assert_eq!(s, truth, "{name}: settled wrongly from {o:?} along {d:?}");
            settled += 1;
        }
        rays += 1;
        blocked += usize::from(truth);
    };
    for k in 0..20_000u64 {
        let u = |j| unit_pair(hash4(7, k, j, 0));
        // From a shell 1–3 sizes away, towards a point of the bounding box.
        let o = centre + unit(u(1)) * size * (1.0 + 2.0 * u(2).0 as f32);
        let target = lo + (hi - lo) * Vec3::new(u(3).0 as f32, u(3).1 as f32, u(4).0 as f32);
        one(o, (target - o).normalize());
        // From a vertex, just off the surface along its normal, in any direction (as the bake).
        let v = (k as usize * 7919) % m.positions.len();
        let o = m.positions[v] + m.normals[v] * RAY_EPSILON;
        one(o, unit(u(5)));
        // Grazing: towards a point on an edge, pushed off it by up to ±12 margins.
        let t = m.triangles[(k as usize * 104_729) % m.triangles.len()];
        let (a, b) = (m.positions[t[0] as usize], m.positions[t[1] as usize]);
        let s = u(6).0 as f32;
        let jitter = (unit(u(7)) * 3e-4) * (2.0 * u(6).1 as f32 - 1.0);
        let on_edge = a + (b - a) * s + jitter;
        let o = centre + unit(u(8)) * size * 2.0;
        one(o, (on_edge - o).normalize());
    }
    assert!(
        blocked > rays / 10 && blocked < rays * 9 / 10,
        "{name}: {blocked} of {rays} blocked: the rays do not probe both sides"
    );
    (rays, settled)
}

#[test]
fn every_shortcut_answers_as_the_triangles() {
    let cases = [
        (
            "seat box",
            placed(
                cuboid(Vec3::new(0.5, 0.4, 0.05)),
                [0.0, 0.0, 15.0],
                Vec3::new(0.0, 0.0, 0.4),
            ),
            "planes",
        ),
        (
            "tilted leg",
            placed(
                cuboid(Vec3::new(0.04, 0.04, 0.375)),
                [20.0, 35.0, 15.0],
                Vec3::new(0.16, 0.2, 0.19),
            ),
            "planes",
        ),
        (
            "ball",
            placed(
                sphere(0.13, 48),
                [0.0, 0.0, 0.0],
                Vec3::new(0.06, 0.03, 0.555),
            ),
            "spheres",
        ),
        (
            "cylinder",
            placed(
                cylinder(0.1, 0.3, 32),
                [30.0, 0.0, 0.0],
                Vec3::new(-0.4, 0.2, 0.15),
            ),
            "planes",
        ),
        (
            "cylinder, fine",
            placed(cylinder(0.1, 0.3, 96), [0.0, 0.0, 0.0], Vec3::ZERO),
            "spheres",
        ),
        (
            "ring (a torus)",
            placed(
                torus(0.14, 0.045, 64),
                [0.0, 0.0, 0.0],
                Vec3::new(0.52, -0.28, 0.045),
            ),
            "torus",
        ),
        (
            "tilted coarse torus",
            placed(
                torus(0.2, 0.08, 12),
                [50.0, 10.0, 0.0],
                Vec3::new(0.1, 0.3, 0.3),
            ),
            "torus",
        ),
        (
            "torus, not said to be one",
            Mesh {
                torus: None,
                ..torus(0.14, 0.045, 64)
            },
            "box",
        ),
        (
            "torus, said to be another",
            Mesh {
                torus: torus(0.14, 0.05, 64).torus,
                ..torus(0.14, 0.045, 64)
            },
            "box",
        ),
    ];
    for (name, m, expect) in cases {
        let (rays, settled) = check(name, &m, expect);
        // The point of the solids: all but the grazing third of the rays (and of those, all but
        // the ones within the margin) never reach the BVH. Measured 0.95–0.97 on the convex
        // parts and 0.77 on the ring (its tube's Newton candidates miss some rays through it);
        // 0.8 and 0.6 leave room for the mix of rays and fail a shell that settles nothing. A
        // finely tessellated cylinder's spheres fit it loosely, and a coarse torus's tubes stand far
        // apart (0.44 settled): they are here for correctness.
        let least = match expect {
            "planes" | "spheres" if name != "cylinder, fine" => 0.8,
            "torus" if name.starts_with("ring") => 0.6,
            _ => 0.0,
        };
        assert!(
            settled as f64 >= least * rays as f64,
            "{name}: only {settled} of {rays} rays settled by the solids"
        );
        eprintln!("{name}: {settled} of {rays} settled without triangles");
    }
}

#[test]
fn an_open_box_is_not_taken_for_a_solid() {
    // A box without its lid (two triangles dropped): a ray through the opening reaches nothing
    // the inner solid would claim.
    let mut m = cuboid(Vec3::splat(0.2));
    m.triangles.retain(|t| {
        let z: f32 = t.iter().map(|&i| m.positions[i as usize].z).sum();
        z < 0.29
    });
    let (rays, _) = check("open box", &m, "box");
    assert!(rays > 0);
    let occ = PartOccluder::new(&m.positions, &m.triangles, m.torus).unwrap();
    // From inside the box, down: the floor is hit; up, out through the opening: nothing, where
    // a solid box would say blocked. (Off the floor's diagonal, where the triangle test of
    // obvhs is not watertight.)
    assert!(occ.occludes(Vec3::new(0.03, -0.02, 0.05), Vec3::NEG_Z));
    assert!(!occ.occludes(Vec3::new(0.03, -0.02, 0.05), Vec3::Z));
}

#[test]
fn a_direction_box_holds_every_direction_to_its_box() {
    use glam::DVec3;
    use relight::dome::CellBounds;
    use relight::scene::DirectionBox;
    let (lo, hi) = (
        DVec3::new(-0.25, -0.2, 0.375),
        DVec3::new(0.27, 0.22, 0.425),
    );
    let mut misses = 0;
    for k in 0..20_000u64 {
        let u = |j| unit_pair(hash4(11, k, j, 0));
        let p = DVec3::new(4.0 * u(1).0 - 2.0, 4.0 * u(1).1 - 2.0, 0.8 * u(2).0 - 0.1);
        let range = DirectionBox::towards_box(p, lo, hi);
        let b = lo + (hi - lo) * DVec3::new(u(3).0, u(3).1, u(4).0);
        let d = (b - p).normalize();
        // A tiny cell around d must overlap the range.
        let phi = d.y.atan2(d.x);
        let cell = CellBounds {
            z_top: d.z,
            z_bottom: d.z,
            phi_start: phi,
            phi_width: 0.0,
        };
        if !range.overlaps(&cell) {
            misses += 1;
            eprintln!("p {p:?} d {d:?} range {range:?}");
        }
    }
    assert_eq!(misses, 0);
}

/// The bake's whole shadow-ray path — which cells it traces ([`relight::bake::cells_to_trace`]:
/// cones and direction boxes), which parts it tests a ray against, and the solids — against
/// tracing every stratum of every cell against every triangle of the object and the ground, for
/// ground points of the small demo all around the stool and the ring. The transport must be the
/// same to the bit: a cell skipped that holds a blocked ray, or a ray settled wrongly, changes it.
#[test]
fn the_bake_transport_equals_tracing_every_ray_against_every_triangle() {
    use glam::DVec2;
    use relight::bake::{cosine_integrals, point_transport};
    use relight::dome::{Dome, DomeSpec};
    use relight::scene::SurfaceKind;
    use std::f64::consts::FRAC_1_PI;
    let p = common::small_demo();
    let dome = Dome::new(DomeSpec {
        cells: 3600,
        ..p.dome.spec()
    })
    .unwrap();
    let ground = cosine_integrals(&dome, glam::DVec3::Z);
    let (w, h) = p.camera.size();
    let (seed, strata) = (5u64, 2u32);
    let (mut points, mut blocked_cells) = (0, 0);
    for k in 0..400u64 {
        let (u, v) = unit_pair(hash4(3, k, 0, 0));
        let px = DVec2::new(u * f64::from(w), v * f64::from(h));
        let Some(dir) = p.camera.ray(px) else {
            continue;
        };
        let Some(hit) = p.scene.intersect(p.camera.position.as_vec3(), dir, true) else {
            continue;
        };
        if hit.kind != SurfaceKind::Ground {
            continue;
        }
        let t = point_transport(
            &p.scene,
            &dome,
            &ground,
            &hit,
            (strata, None),
            seed,
            k,
            None,
        );
        let origin = hit.ray_origin();
        let n = hit.normal.as_dvec3();
        for (i, cell) in dome.cells().iter().enumerate() {
            let e = ground[i];
            if e <= 0.0 {
                continue;
            }
            let (mut sc, mut so, mut ss) = (0.0, 0.0, 0.0);
            for j in 0..strata * strata {
                let (a, b) = (f64::from(j / strata), f64::from(j % strata));
                let (ju, jv) = unit_pair(hash4(seed, k, i as u64, u64::from(j)));
                // The bake's directions (`CellSampler`, held to the cell's parametrization by
                // tests/dome.rs): this test is of what is traced, not of where.
                let d = cell
                    .sampler
                    .direction((a + ju) / f64::from(strata), (b + jv) / f64::from(strata));
                let c = n.dot(d);
                if c <= 0.0 {
                    continue;
                }
                sc += c;
                let df = d.as_vec3();
                if p.scene.blocked_by_real(origin, df) {
                    continue;
                }
                ss += c;
                if p.scene.object().occludes_by_triangles(origin, df) {
                    continue;
                }
                so += c;
            }
            let (vo, vs) = if sc > 0.0 {
                (so / sc, ss / sc)
            } else {
                (1.0, 1.0)
            };
            let (o, s) = ((FRAC_1_PI * e * vo) as f32, (FRAC_1_PI * e * vs) as f32);
            assert_eq!(
                (t.with_object[i].to_bits(), t.without_object[i].to_bits()),
                (o.to_bits(), s.to_bits()),
                "point {k} ({:?}), cell {i}: bake ({}, {}) against every ray ({o}, {s})",
                hit.position,
                t.with_object[i],
                t.without_object[i]
            );
            blocked_cells += usize::from(vo < 1.0);
        }
        points += 1;
    }
    // The check means something only if the points see the object: measured 380 ground points,
    // 70 289 cells with a blocked ray.
    assert!(
        points >= 100 && blocked_cells >= 1000,
        "{points} points, {blocked_cells} cells"
    );
    eprintln!("{points} ground points, {blocked_cells} cells with a blocked ray: bit-equal");
}
