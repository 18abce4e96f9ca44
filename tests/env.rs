//! Environments: a lat-long EXR reads back where it was written, and its energy is kept on a grid.

use glam::DVec3;
use relight::dome::{Domain, Dome, DomeSpec};
use relight::env::{Environment, LatLongEnv, MixedSky, ProceduralSky};
use relight::image_io::write_exr_layers;

#[test]
fn a_latlong_exr_reads_back_in_the_documented_orientation() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (64usize, 32usize);
    // Dim sky, one bright texel at the image centre row/column: elevation ~0, azimuth 0 (+x).
    let mut px = vec![[0.1f32, 0.2, 0.3]; w * h];
    px[(h / 2) * w + w / 2] = [500.0, 400.0, 300.0];
    // A NaN texel reads as 0 rather than poisoning the environment.
    px[3] = [f32::NAN, 1.0, 1.0];
    let path = dir.path().join("env.exr");
    write_exr_layers(&path, w as u32, h as u32, &[("rgb", &px)]).unwrap();
    let env = LatLongEnv::open(&path).unwrap();
    // The bright texel spans elevation [-5.6°, 0°] and azimuth [-5.6°, 0°] (u = W/2 → φ = 0 going
    // clockwise): its centre direction is slightly below the horizon, slightly to −y.
    let d = DVec3::new(1.0, -0.049, -0.049).normalize();
    assert_eq!(env.radiance(d), DVec3::new(500.0, 400.0, 300.0));
    assert_eq!(
        env.radiance(DVec3::Z),
        DVec3::new(0.1, 0.2, 0.3).as_vec3().as_dvec3()
    );
    // Rotating by 90° moves it to +y.
    let turned = LatLongEnv::open(&path).unwrap().rotated(90.0);
    assert_eq!(
        turned
            .radiance(DVec3::new(0.049, 1.0, -0.049).normalize())
            .x,
        500.0
    );
    // Not 2:1: a clear error naming the file.
    let bad = dir.path().join("square.exr");
    write_exr_layers(&bad, 8, 8, &[("rgb", &vec![[1.0f32; 3]; 64])]).unwrap();
    let e = LatLongEnv::open(&bad).unwrap_err().to_string();
    assert!(e.contains("square.exr") && e.contains("8x8"), "{e}");
}

#[test]
fn cell_means_keep_the_energy_of_small_suns() {
    let grid = Dome::new(DomeSpec {
        cells: 4096,
        domain: Domain::Sphere,
    })
    .unwrap();
    for env in [
        ProceduralSky::parse("sunny:30:20").unwrap(),
        ProceduralSky::overcast(),
        ProceduralSky::parse("room:40").unwrap(),
    ] {
        let means = env.cell_means(grid.partition());
        let area = grid.partition().cell_solid_angle();
        let energy: f64 = means.iter().map(|m| m.y * area).sum();
        // Independent: the sun's energy in closed form plus the sky by fine quadrature.
        let fine = Dome::new(DomeSpec {
            cells: 1 << 16,
            domain: Domain::Sphere,
        })
        .unwrap();
        let fa = fine.partition().cell_solid_angle();
        let sky: f64 = fine
            .cells()
            .iter()
            .map(|c| env.radiance_without_disks(c.bounds.centre()).y * fa)
            .sum();
        let sun: f64 = env
            .disks()
            .iter()
            .map(|s| s.radiance.y * s.solid_angle())
            .sum();
        let expected = sky + sun;
        assert!(
            (energy - expected).abs() / expected < 2e-3,
            "{}: {energy} vs {expected}",
            env.name
        );
    }
    // The day's sky changes: overcast at the end, with no sun left.
    assert!(MixedSky::day(0.1).disks()[0].radiance.y > 1e3);
    assert_eq!(MixedSky::day(1.0).segment(), "overcast");
    assert!(MixedSky::day(1.0).disks()[0].radiance.y == 0.0);
}

/// A lat-long map of random radiance with a sun one texel wide at `sun` (column, row), 1e4
/// times brighter: the case where the sub-texel sampling this replaced scaled the sun by the
/// cell's coverage.
fn hdri(w: usize, h: usize, seed: u64, sun: (usize, usize)) -> LatLongEnv {
    use relight::rng::hash4;
    let mut px: Vec<[f32; 3]> = (0..w * h)
        .map(|i| {
            let v = |c| (hash4(seed, i as u64, c, 0) % 1000) as f32 / 1000.0;
            [v(0), v(1), v(2)]
        })
        .collect();
    px[sun.1 * w + sun.0] = [2e4, 1.8e4, 1.5e4];
    LatLongEnv::from_texels(w, h, px)
}

/// `(Σ_t L_t |Ω_t|, Σ_t L_t ∫_t max(0, z) dΩ)` over the texels of `env`'s rows `0..rows`, in
/// closed form: row `y` spans `z ∈ [cos(π(y+1)/H), cos(πy/H)]`, a column `2π/W` of azimuth.
fn texel_sums(texels: &[[f32; 3]], w: usize, h: usize, rows: usize) -> (DVec3, DVec3) {
    use std::f64::consts::PI;
    let (mut power, mut cosine) = (DVec3::ZERO, DVec3::ZERO);
    for y in 0..rows {
        let (zt, zb) = (
            (PI * y as f64 / h as f64).cos(),
            (PI * (y + 1) as f64 / h as f64).cos(),
        );
        let d_phi = 2.0 * PI / w as f64;
        for t in &texels[y * w..(y + 1) * w] {
            let l = DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]));
            power += l * (zt - zb) * d_phi;
            cosine += l * (0.5 * (zt.max(0.0).powi(2) - zb.max(0.0).powi(2))) * d_phi;
        }
    }
    (power, cosine)
}

/// Issue 13: a lat-long HDRI on a quadrature grid keeps its power exactly (the texel sum, to
/// 1e-10; measured 3e-14, rounding), and a constant map reads as that constant in every cell; on
/// every grid, rotation and sun position, cell boundaries included.
#[test]
fn latlong_cell_means_conserve_power_exactly() {
    let (w, h) = (128usize, 64usize);
    let mut worst = 0.0f64;
    for (cells, domain) in [
        (400, Domain::Sphere),
        (4096, Domain::Sphere),
        (65_536, Domain::Sphere),
        (4096, Domain::UpperHemisphere),
    ] {
        let grid = Dome::new(DomeSpec { cells, domain }).unwrap();
        let area = grid.partition().cell_solid_angle();
        let rows = if domain == Domain::Sphere { h } else { h / 2 };
        for (seed, sun, turn) in [(1, (5, 3), 0.0), (2, (64, 20), 37.0), (3, (127, 31), 211.5)] {
            let env = hdri(w, h, seed, sun).rotated(turn);
            let means = env.cell_means(grid.partition());
            let power: DVec3 = means.iter().map(|m| *m * area).sum();
            let want = texel_sums(env.texels(), w, h, rows).0;
            let err = ((power - want).abs() / want).max_element();
            worst = worst.max(err);
            // The issue asks 1e-4; exact overlaps leave f64 rounding over 65 536 cells (measured
            // 2.9e-14), so 1e-10 still leaves room and catches a lost sliver of one texel.
            assert!(
                err < 1e-10,
                "{cells} cells, seed {seed}: {power} against {want}"
            );
        }
        // A constant map: every cell that constant (an overlap lost or counted twice shows).
        let flat = LatLongEnv::from_texels(w, h, vec![[0.5, 1.0, 2.0]; w * h]).rotated(13.0);
        for (k, m) in flat.cell_means(grid.partition()).iter().enumerate() {
            assert!(
                (*m - DVec3::new(0.5, 1.0, 2.0)).abs().max_element() < 1e-9,
                "{cells} cells: cell {k} {m}"
            );
        }
    }
    eprintln!("worst relative power error {worst:.2e}");
}

/// Issue 13: the truth renderer's unoccluded ground irradiance under an HDRI equals the texels'
/// `Σ L ∫ max(0, z) dΩ` in closed form, to 1e-3: each cell's light at its luminance centroid, so
/// that what is left is colour varying inside a cell. Before, a one-texel sun was scaled by its
/// cell's coverage and the ground was off by −3 % to +3.6 % on real HDRIs; with the cells'
/// centres instead of their centroids, a sun 5° above the horizon is 1.9e-3 off.
#[test]
fn ground_irradiance_under_an_hdri_is_the_texels_cosine_sum() {
    use relight::eval::truth::Quadrature;
    let (w, h) = (256usize, 128usize);
    let mut worst = 0.0f64;
    for (seed, sun) in [(4, (10, 10)), (5, (100, 40)), (6, (200, 60)), (7, (31, 3))] {
        let env = hdri(w, h, seed, sun);
        let q = Quadrature::new(&env, Domain::UpperHemisphere, 65_536).unwrap();
        let want = texel_sums(env.texels(), w, h, h / 2).1;
        let got = q.unoccluded_ground();
        let err = ((got - want).abs() / want).max_element();
        worst = worst.max(err);
        // The issue asks 1e-3; measured 7.8e-6 (colour varying inside a cell), bound 13x that:
        // the cells' centres instead of their centroids give 1.9e-3.
        assert!(
            err < 1e-4,
            "sun at {sun:?}: {got} against {want} ({err:.2e})"
        );
    }
    eprintln!("worst relative ground irradiance error {worst:.2e}");
}

/// Issue 13: the working space's matrices are the published ones (sRGB → XYZ of IEC 61966-2-1;
/// Bradford D50 → D65 as Lindbloom tabulates it), and any space's white maps to `(1, 1, 1)`.
#[test]
fn primaries_and_white_points_convert_as_published() {
    use relight::color::primaries::{Chromaticities, D50, REC709, bradford, to_working};
    let m = REC709.to_xyz().unwrap();
    let srgb = glam::DMat3::from_cols_array_2d(&[
        [0.4124, 0.2126, 0.0193],
        [0.3576, 0.7152, 0.1192],
        [0.1805, 0.0722, 0.9505],
    ]);
    // The standard prints 4 digits.
    assert!(m.abs_diff_eq(srgb, 1e-4), "{m}");
    let b = bradford(D50, REC709.white);
    let lindbloom = glam::DMat3::from_cols_array_2d(&[
        [0.9555766, -0.0282895, 0.0122982],
        [-0.0230393, 1.0099416, -0.0204830],
        [0.0631636, 0.0210077, 1.3299098],
    ]);
    // Lindbloom's whites are XYZ to 5 digits, ours xy to 4: they differ by ~1e-4.
    assert!(b.abs_diff_eq(lindbloom, 1e-3), "{b}");
    assert!(to_working(&REC709).unwrap().is_none());
    let d50_srgb = Chromaticities {
        white: D50,
        ..REC709
    };
    let to = to_working(&d50_srgb).unwrap().unwrap();
    assert!(
        (to * glam::DVec3::ONE - glam::DVec3::ONE)
            .abs()
            .max_element()
            < 1e-9
    );
    // Content relative to a D50 white, moved to D65: grey stays grey, a pure red gets redder
    // (1.105) and a pure blue less blue (0.962), the direction an independent renderer showed
    // (ground 17 % redder, 28 % less blue under such an HDRI).
    let (red, blue) = (to * glam::DVec3::X, to * glam::DVec3::Z);
    assert!(red.x > 1.05 && blue.z < 0.97, "{red} {blue}");
    let degenerate = Chromaticities {
        red: glam::DVec2::new(0.3, 0.0),
        ..REC709
    };
    assert!(to_working(&degenerate).is_err());
}

/// Issue 13: an EXR's `chromaticities` are honoured on load: sRGB primaries with a D50 white (as
/// one common CC0 HDRI carries) read as the converted colours, white as white; a file without the
/// attribute, or with Rec. 709's, reads unchanged; a degenerate one is an error naming the file.
#[test]
fn an_exr_with_other_chromaticities_is_converted_on_load() {
    use exr::prelude::*;
    use relight::color::primaries::{Chromaticities, D50, REC709, to_working};
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (8usize, 4usize);
    let texel = |i: usize| -> [f32; 3] {
        match i % 4 {
            0 => [1.0, 1.0, 1.0],
            1 => [1.0, 0.0, 0.0],
            2 => [0.2, 0.5, 0.9],
            _ => [0.0, 0.0, 1.0],
        }
    };
    let write = |name: &str, c: Option<Chromaticities>| {
        let path = dir.path().join(name);
        let mut attributes = ImageAttributes::new(IntegerBounds::from_dimensions((w, h)));
        attributes.chromaticities = c.map(|c| {
            let v = |p: glam::DVec2| Vec2(p.x as f32, p.y as f32);
            exr::meta::attribute::Chromaticities {
                red: v(c.red),
                green: v(c.green),
                blue: v(c.blue),
                white: v(c.white),
            }
        });
        let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
            let t = texel(p.y() * w + p.x());
            (t[0], t[1], t[2])
        });
        let layer = Layer::new(
            (w, h),
            LayerAttributes::named("rgb"),
            Encoding::FAST_LOSSLESS,
            channels,
        );
        Image::from_layers(attributes, vec![layer])
            .write()
            .to_file(&path)
            .unwrap();
        path
    };
    let d50 = Chromaticities {
        white: D50,
        ..REC709
    };
    let m = to_working(&d50).unwrap().unwrap();
    let converted = LatLongEnv::open(&write("d50.exr", Some(d50))).unwrap();
    let plain = LatLongEnv::open(&write("plain.exr", None)).unwrap();
    let rec709 = LatLongEnv::open(&write("rec709.exr", Some(REC709))).unwrap();
    for i in 0..w * h {
        let t = glam::DVec3::from(texel(i).map(f64::from));
        let want = (m * t).max(glam::DVec3::ZERO);
        let got = glam::DVec3::from(converted.texels()[i].map(f64::from));
        // f32 texels and an f32 matrix: 1e-6 of rounding, bound 1e-5.
        assert!(
            (got - want).abs().max_element() < 1e-5,
            "texel {i}: {got} against {want}"
        );
        assert_eq!(plain.texels()[i], texel(i));
        assert_eq!(rec709.texels()[i], texel(i));
    }
    // White stays white; pure red is no longer pure red.
    assert!(
        (glam::DVec3::from(converted.texels()[0].map(f64::from)) - glam::DVec3::ONE)
            .abs()
            .max_element()
            < 1e-5
    );
    assert!(converted.texels()[1] != [1.0, 0.0, 0.0]);
    let bad = Chromaticities {
        green: glam::DVec2::new(0.3, 0.0),
        ..REC709
    };
    let e = LatLongEnv::open(&write("bad.exr", Some(bad)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.exr") && e.contains("chromaticities"), "{e}");
}

/// The benches' per-cell light of an environment (`eval::bounces::cell_radiance`, what
/// `relight bench harmonics`, `bounces` and `calib check` blend the bundle with) keeps a lat-long
/// map's power as its exact cell means do. It point-sampled each 400-cell cell 8 × 8 before: a
/// one-texel sun landed on a sample or not, and the demo object's error under an exported
/// sunny map went from 7.6 % to 27.7 % at 1024 texels wide and 74 % at 2048.
#[test]
fn cell_radiance_of_a_latlong_map_keeps_its_power() {
    let (w, h) = (256usize, 128usize);
    let grid = Dome::new(DomeSpec {
        cells: 400,
        domain: Domain::UpperHemisphere,
    })
    .unwrap();
    let area = grid.partition().cell_solid_angle();
    for (seed, sun) in [(4, (17, 20)), (5, (200, 50))] {
        let env = hdri(w, h, seed, sun);
        let r = relight::eval::bounces::cell_radiance(&env, &grid);
        let power: DVec3 = r.iter().map(|m| m.as_dvec3() * area).sum();
        let want = texel_sums(env.texels(), w, h, h / 2).0;
        let err = ((power - want).abs() / want).max_element();
        // f32 per cell: measured below 1e-6 of the power. The 8 × 8 samples missed or repeated
        // the sun, whose power is most of the map's.
        assert!(
            err < 1e-5,
            "seed {seed}: {power} against {want} ({err:.2e})"
        );
    }
}
