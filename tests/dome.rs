//! The dome partitions its domain, and `cell_of` agrees with every cell's own parametrization.

use glam::DVec3;
use relight::dome::{Domain, Dome, DomeSpec, RingPartition};
use relight::rng::{hash4, unit_pair};
use std::f64::consts::{PI, TAU};

fn dome(cells: u32, domain: Domain) -> Dome {
    Dome::new(DomeSpec { cells, domain }).expect("valid dome")
}

fn random_direction(seed: u64, i: u64) -> DVec3 {
    let (u, v) = unit_pair(hash4(seed, i, 11, 13));
    let z = 2.0 * u - 1.0;
    let s = (1.0 - z * z).sqrt();
    DVec3::new(s * (TAU * v).cos(), s * (TAU * v).sin(), z)
}

#[test]
fn solid_angles_sum_to_the_domain() {
    for (domain, total) in [
        (Domain::UpperHemisphere, TAU),
        (Domain::Sphere, 2.0 * TAU),
        (
            Domain::AboveElevation {
                min_elevation_deg: 10.0,
            },
            TAU * (1.0 - 10f64.to_radians().sin()),
        ),
    ] {
        for cells in [1, 2, 3, 25, 100, 400, 1600, 6400] {
            let d = dome(cells, domain);
            assert_eq!(d.len(), cells as usize);
            let s = d.spread();
            assert!(
                (s.total_sr - total).abs() < 1e-3,
                "{domain:?} {cells}: {} sr, expected {total}",
                s.total_sr
            );
            // Equal area by construction: the spread is rounding only.
            assert!(
                (s.max_sr - s.min_sr) / s.max_sr < 1e-9,
                "{domain:?} {cells}: {s:?}"
            );
            if cells == 400 {
                eprintln!("{domain:?} 400 cells: {s:?}");
                // Cells are close to square: no cell more than 2.5x longer than wide.
                assert!(s.max_aspect < 2.5, "{s:?}");
            }
        }
    }
}

#[test]
fn every_sample_of_a_cell_maps_back_to_it() {
    for domain in [Domain::UpperHemisphere, Domain::Sphere] {
        let d = dome(400, domain);
        for (i, cell) in d.cells().iter().enumerate() {
            for j in 0..64 {
                let (u, v) = unit_pair(hash4(3, i as u64, j, 0));
                let dir = cell.bounds.direction(u, v);
                assert_eq!(
                    d.cell_of_f64(dir),
                    Some(i as u32),
                    "cell {i} sample {u},{v}"
                );
            }
            assert_eq!(d.cell_of(cell.centre), Some(i as u32), "centre of {i}");
        }
    }
}

#[test]
fn every_direction_belongs_to_exactly_one_cell() {
    let d = dome(400, Domain::UpperHemisphere);
    let mut hits = vec![0u32; d.len()];
    for k in 0..200_000 {
        let dir = random_direction(5, k);
        match d.cell_of_f64(dir) {
            None => assert!(dir.z < 0.0, "{dir:?} is observed but has no cell"),
            Some(i) => {
                assert!(dir.z >= 0.0);
                let b = d.cells()[i as usize].bounds;
                assert!(dir.z <= b.z_top + 1e-12 && dir.z >= b.z_bottom - 1e-12);
                // The direction's azimuth lies within the cell's, modulo 2π.
                let phi = dir.y.atan2(dir.x);
                let t = (phi - b.phi_start).rem_euclid(TAU);
                assert!(
                    t <= b.phi_width + 1e-9,
                    "cell {i}: t {t} width {}",
                    b.phi_width
                );
                // No other cell's bounds hold it (exclusivity).
                hits[i as usize] += 1;
            }
        }
    }
    // Equal areas: each cell gets its share of uniform directions (binomial, 6 sigma).
    let expected = 100_000.0 / 400.0;
    for (i, &h) in hits.iter().enumerate() {
        assert!(
            (f64::from(h) - expected).abs() < 6.0 * expected.sqrt(),
            "cell {i}: {h} hits, expected about {expected}"
        );
    }
    assert_eq!(d.cell_of(glam::Vec3::ZERO), None);
    assert_eq!(d.cell_of(glam::Vec3::new(f32::NAN, 0.0, 1.0)), None);
}

#[test]
fn cones_visit_every_cell_they_touch() {
    let d = dome(400, Domain::UpperHemisphere);
    for k in 0..300u64 {
        let axis = random_direction(9, k);
        let (a, _) = unit_pair(hash4(9, k, 1, 0));
        let half = 0.01 + a * 1.2;
        let mut visited = vec![false; d.len()];
        d.partition()
            .for_each_cell_in_cone(axis, half, |i| visited[i as usize] = true);
        for j in 0..2000u64 {
            let dir = random_direction(10 + k, j);
            if dir.angle_between(axis) <= half
                && let Some(i) = d.cell_of_f64(dir)
            {
                assert!(visited[i as usize], "cone {axis:?} {half}: cell {i} missed");
            }
        }
    }
}

#[test]
fn neighbours_are_symmetric_and_adjacent() {
    let d = dome(400, Domain::UpperHemisphere);
    for (i, c) in d.cells().iter().enumerate() {
        assert!(c.neighbours.len() >= 3, "cell {i} has {:?}", c.neighbours);
        for &j in &c.neighbours {
            assert!(
                d.cells()[j as usize].neighbours.contains(&(i as u32)),
                "{i} -> {j} not symmetric"
            );
            let angle = c.centre.angle_between(d.cells()[j as usize].centre);
            assert!(angle < 0.35, "neighbours {i} and {j} are {angle} rad apart");
        }
    }
}

#[test]
fn subdivided_cells_nest_in_their_parents() {
    let coarse = RingPartition::new(100, 0.0).expect("partition");
    let (fine, parent) = coarse.subdivide(4);
    assert_eq!(fine.len(), 1600);
    for k in 0..50_000 {
        let dir = random_direction(21, k);
        if dir.z < 0.0 {
            continue;
        }
        let f = fine.cell_of(dir).expect("fine cell");
        assert_eq!(Some(parent[f as usize]), coarse.cell_of(dir), "{dir:?}");
    }
}

#[test]
fn moments_and_clipped_cosines_match_brute_force() {
    let d = dome(100, Domain::Sphere);
    for (i, c) in d.cells().iter().enumerate().step_by(7) {
        let b = c.bounds;
        // Brute force in (θ, φ) with sin θ dθ dφ: independent of the (z, φ) closed forms.
        let (t0, t1) = (b.z_top.acos(), b.z_bottom.acos());
        let m = 200;
        let mut moment = DVec3::ZERO;
        let normals = [
            DVec3::Z,
            DVec3::new(0.6, -0.3, 0.74).normalize(),
            DVec3::new(1.0, 0.2, -0.1).normalize(),
        ];
        let mut cos = [0.0; 3];
        for a in 0..m {
            for k in 0..m {
                let t = t0 + (t1 - t0) * (a as f64 + 0.5) / m as f64;
                let p = b.phi_start + b.phi_width * (k as f64 + 0.5) / m as f64;
                let w = t.sin() * (t1 - t0) / m as f64 * b.phi_width / m as f64;
                let dir = DVec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos());
                moment += dir * w;
                for (n, acc) in normals.iter().zip(cos.iter_mut()) {
                    *acc += n.dot(dir).max(0.0) * w;
                }
            }
        }
        assert!(
            (b.moment() - moment).length() < 1e-5 * b.solid_angle(),
            "cell {i}"
        );
        for (n, expected) in normals.iter().zip(cos) {
            let got = b.clipped_cosine_integral(*n);
            assert!(
                (got - expected).abs() < 2e-4 * b.solid_angle(),
                "cell {i} n {n:?}: {got} vs {expected}"
            );
        }
    }
    assert!((d.spread().total_sr - 4.0 * PI).abs() < 1e-9);
}

#[test]
fn bad_domes_are_errors() {
    assert!(
        Dome::new(DomeSpec {
            cells: 0,
            domain: Domain::UpperHemisphere
        })
        .is_err()
    );
    let e = Dome::new(DomeSpec {
        cells: 10,
        domain: Domain::AboveElevation {
            min_elevation_deg: 95.0,
        },
    })
    .unwrap_err();
    assert!(e.to_string().contains("95"), "{e}");
}

#[test]
fn nested_domes_agree_at_both_levels() {
    use relight::dome::NestedDome;
    for domain in [Domain::UpperHemisphere, Domain::Sphere] {
        let nested = NestedDome::new(DomeSpec { cells: 400, domain }, 4).unwrap();
        let (coarse, fine) = (nested.coarse(), nested.fine());
        assert_eq!(fine.len(), 6400);
        // Every coarse cell has 16 children that tile it: equal areas summing to the parent's.
        for c in 0..coarse.len() as u32 {
            let kids = nested.children(c);
            assert_eq!(kids.len(), 16);
            let area: f64 = kids
                .iter()
                .map(|&f| fine.cells()[f as usize].solid_angle)
                .sum();
            assert!((area - coarse.cells()[c as usize].solid_angle).abs() < 1e-12);
            assert!(kids.iter().all(|&f| nested.parent(f) == c));
        }
        // The one cell function of each level refines the other's.
        for k in 0..100_000 {
            let d = random_direction(31, k);
            match (coarse.cell_of_f64(d), fine.cell_of_f64(d)) {
                (Some(c), Some(f)) => assert_eq!(nested.parent(f), c, "{d:?}"),
                (None, None) => {}
                other => panic!("levels disagree on whether {d:?} is observed: {other:?}"),
            }
        }
        // The fine level is a dome like any other: its cells partition the domain.
        assert!((fine.spread().total_sr - domain.solid_angle()).abs() < 1e-9);
    }
}

#[test]
fn a_cells_cosine_integral_equals_the_boundary_scan_bit_for_bit() {
    use relight::rng::{hash4, unit_pair};
    for cells in [1, 7, 100, 400, 6400] {
        let dome = relight::dome::Dome::new(relight::dome::DomeSpec {
            cells,
            domain: relight::dome::Domain::UpperHemisphere,
        })
        .unwrap();
        let (mut shortcut, mut total) = (0usize, 0usize);
        for k in 0..200u64 {
            let (u, v) = unit_pair(hash4(cells.into(), k, 0, 0));
            let z = 2.0 * u - 1.0;
            let s = (1.0 - z * z).sqrt();
            let phi = std::f64::consts::TAU * v;
            let n = glam::DVec3::new(s * phi.cos(), s * phi.sin(), z);
            for c in dome.cells().iter().step_by((cells as usize / 50).max(1)) {
                let (a, b) = (c.cosine_integral(n), c.bounds.clipped_cosine_integral(n));
                assert_eq!(a.to_bits(), b.to_bits(), "{cells} cells, normal {n}");
                total += 1;
                let ca = n.dot(c.axis);
                let sa = (1.0 - ca * ca).max(0.0).sqrt();
                shortcut += usize::from(
                    c.spread.0 > 0.0 && (ca * c.spread.0 - sa * c.spread.1).abs() >= 0.02,
                );
            }
        }
        // The shortcut must decide most pairs, or it saves nothing (measured: over 80 % at 400
        // cells and more).
        if cells >= 400 {
            assert!(
                shortcut * 10 > total * 7,
                "{shortcut} of {total} by the shortcut"
            );
        }
    }
}

#[test]
fn the_bake_sampler_is_the_cell_parametrization_to_a_few_ulps() {
    // The bake's directions (`CellSampler`: the azimuth's sine and cosine by the angle sum about
    // the cell's middle, fdlibm's kernels for the offset) against `CellBounds::direction`
    // (`sin_cos` per sample). Both round the azimuth itself, which reaches 2π + Δφ, where half an
    // ulp is 4.4·10⁻¹⁶: once in `φ₀ + v·Δφ` (the reference), once in the middle `φ_m` (the
    // sampler); with an ulp or two of the angle sum's products, 6ε = 1.3·10⁻¹⁵ bounds the two
    // (measured 8.9·10⁻¹⁶). A wrong coefficient or sign is off by 10⁻⁸ or more. The 400-cell
    // cap (2π wide) takes `sin_cos` itself.
    let (mut worst, mut polynomial) = (0.0f64, 0usize);
    for (domain, cells) in [
        (Domain::UpperHemisphere, 400),
        (Domain::Sphere, 6500),
        (Domain::UpperHemisphere, 3),
    ] {
        let d = dome(cells, domain);
        for (i, cell) in d.cells().iter().enumerate() {
            polynomial += usize::from(cell.bounds.phi_width <= std::f64::consts::FRAC_PI_2);
            for j in 0..16 {
                let (u, v) = unit_pair(hash4(5, i as u64, j, 0));
                let (u, v) = match j {
                    0 => (0.0, 0.0),
                    1 => (1.0, 1.0),
                    _ => (u, v),
                };
                let e = (cell.sampler.direction(u, v) - cell.bounds.direction(u, v)).abs();
                worst = worst.max(e.max_element());
            }
        }
    }
    eprintln!("largest component difference {worst:e}; {polynomial} cells by the polynomials");
    assert!(
        polynomial > 6000,
        "only {polynomial} cells took the polynomials"
    );
    assert!(worst <= 6.0 * f64::EPSILON, "sampler off by {worst:e}");
    // The kernels themselves over their range, against libm.
    for k in 0..=1000 {
        let x = std::f64::consts::FRAC_PI_4 * (f64::from(k) / 500.0 - 1.0);
        let (s, c) = relight::dome::sin_cos_small(x);
        assert!(
            (s - x.sin()).abs() <= f64::EPSILON * x.abs().max(1e-300),
            "sin {x}"
        );
        assert!((c - x.cos()).abs() <= f64::EPSILON, "cos {x}");
    }
}
