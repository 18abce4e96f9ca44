//! The adaptive cut against uniform domes, under a sun, against the truth renderer (small demo).

mod common;

use glam::Vec3;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::bundle::Bundle;
use relight::calib::{DEMO_PROBE, ProbeCalib, parse_probe};
use relight::config::Pipeline;
use relight::cut::{cut, cut_within_error, fine_variation};
use relight::dome::Dome;
use relight::env::{Environment, ProceduralSky};
use relight::eval::accuracy::accuracy;
use relight::eval::synth::{bracketed_hdr, render_probe};
use relight::eval::truth::{Quadrature, render_with};
use relight::probe::{ProbeFrame, ProbeSampler};
use relight::prune::cell_energy;
use std::path::Path;

fn pipeline(cells: u32, strata: u32, fine: Option<u32>) -> Pipeline {
    let mut f = common::Fixture::small_demo()
        .set("dome.cells", cells)
        .set("bake.strata", strata);
    if let Some(k) = fine {
        f = f.add("bake.fine_split", k);
    }
    Pipeline::from_str(&f.text(), Path::new("tests/small-demo.toml")).unwrap()
}

fn weights(probe: &ProbeCalib, dome: &Dome, env: &dyn Environment, white: f32) -> Vec<Vec3> {
    let hdr = bracketed_hdr(&render_probe(env, probe, 2), white, 0.004, 3);
    ProbeSampler::new(probe, dome)
        .sample(&ProbeFrame::Linear {
            width: 512,
            height: 512,
            data: &hdr,
        })
        .unwrap()
        .radiance
}

#[test]
fn a_400_frame_cut_is_as_sharp_as_6400_cells_under_a_sun_and_lamps() {
    let dir = tempfile::tempdir().unwrap();
    let probe = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    // Strata as `relight bench trade` picks them: 4×4 at 400 cells, 2×2 per fine cell.
    let uniform400 = pipeline(400, 4, None);
    let uniform6400 = pipeline(6400, 2, None);
    let nested = pipeline(100, 2, Some(8));
    let b400 = common::baked(&uniform400, dir.path(), "u400.bundle");
    let b6400 = common::baked(&uniform6400, dir.path(), "u6400.bundle");
    let bcut = common::baked(&nested, dir.path(), "cut.bundle");
    let nd = bcut.nested().expect("a nested bundle");
    assert_eq!(bcut.sources(), 100 + 6400);
    let energy = cell_energy(&bcut);
    let variation = fine_variation(&bcut);
    let p = &uniform400;
    let score =
        |b: &Bundle, r: &[Vec3], kept: &[u32], truth: &relight::eval::truth::TruthImages| {
            let mut sums = BlendSums::default();
            blend_into(b, r, kept, &mut sums);
            accuracy(b, &sums, truth)
        };
    let all = |n: usize| (0..n as u32).collect::<Vec<_>>();
    for sky in ["sunny:40:60", "room"] {
        let env = ProceduralSky::parse(sky).unwrap();
        let q = Quadrature::new(&env, p.dome.spec().domain, 16_384).unwrap();
        let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
        let white = 1.1 * relight::eval::world::percentile_green(&truth.without_object, 0.99);
        let e400 = score(
            &b400,
            &weights(&probe, b400.dome(), &env, white),
            &all(400),
            &truth,
        );
        let e6400 = score(
            &b6400,
            &weights(&probe, b6400.dome(), &env, white),
            &all(6400),
            &truth,
        );
        let fine = weights(&probe, nd.fine(), &env, white);
        let c = cut(nd, &fine, &energy, &variation, 400);
        assert_eq!(c.frames, 400);
        let ecut = score(&bcut, &c.weights, &c.kept, &truth);
        eprintln!(
            "{sky}: shadow ratio rel. RMSE: uniform 400 {:.2} %, uniform 6400 {:.2} %, cut at 400 frames {:.2} %; \
             object: {:.2} %, {:.2} %, {:.2} %",
            100.0 * e400.rel_rmse_shadow,
            100.0 * e6400.rel_rmse_shadow,
            100.0 * ecut.rel_rmse_shadow,
            100.0 * e400.rel_rmse_object,
            100.0 * e6400.rel_rmse_object,
            100.0 * ecut.rel_rmse_object,
        );
        // Issue 5's targets on the shadows: within 1.2x of uniform 6400 and 2x better than uniform
        // 400. Bake and probe noise are seeded, so these numbers are the same on every run: 1.06x
        // and 2.12x under the sun, 1.08x and 5.9x under the lamps (`relight bench trade` at
        // 640x480: 1.17x / 2.02x and 1.05x / 6.1x).
        assert!(
            ecut.rel_rmse_shadow <= 1.2 * e6400.rel_rmse_shadow,
            "{sky}: cut {ecut:?} vs uniform 6400 {e6400:?}"
        );
        assert!(
            ecut.rel_rmse_shadow <= 0.5 * e400.rel_rmse_shadow,
            "{sky}: cut {ecut:?} vs uniform 400 {e400:?}"
        );
        assert!(ecut.rel_rmse_object < e400.rel_rmse_object, "{sky}");
    }
}

#[test]
fn the_cut_never_exceeds_its_estimated_error_on_random_skies() {
    use relight::rng::{hash4, unit_pair};
    let dir = tempfile::tempdir().unwrap();
    let nested = pipeline(100, 1, Some(4));
    let b = common::baked(&nested, dir.path(), "cut.bundle");
    let nd = b.nested().unwrap();
    let (nc, nf) = (nd.coarse().len(), nd.fine().len());
    let energy = cell_energy(&b);
    let variation = fine_variation(&b);
    let lum = |v: &[f32; 3]| {
        0.2126 * f64::from(v[0]) + 0.7152 * f64::from(v[1]) + 0.0722 * f64::from(v[2])
    };
    // Luminance of I over the region: object pixels, and influence pixels with and without the object.
    let image = |s: &BlendSums| -> Vec<f64> {
        let mut v: Vec<f64> = s.object.iter().map(lum).collect();
        v.extend(s.unshadowed.iter().map(lum));
        v.extend(
            s.unshadowed
                .iter()
                .zip(&s.shadow)
                .map(|(a, d)| lum(a) - lum(d)),
        );
        v
    };
    let (mut exact, mut approx) = (BlendSums::default(), BlendSums::default());
    for seed in 0..6u64 {
        // Heavy-tailed random fine radiance: a few very bright cells (suns, lamps) over a dim sky.
        let fine: Vec<Vec3> = (0..nf)
            .map(|f| {
                let (a, c) = unit_pair(hash4(seed, f as u64, 9, 0));
                let s = (10.0 * a * a * a).exp() as f32 * 1e-3;
                Vec3::new(s, s * (0.6 + 0.4 * c as f32), s * 0.8)
            })
            .collect();
        let mut w = vec![Vec3::ZERO; nc + nf];
        w[nc..].copy_from_slice(&fine);
        blend_into(
            &b,
            &w,
            &(nc as u32..(nc + nf) as u32).collect::<Vec<_>>(),
            &mut exact,
        );
        for frames in [nc, nc + 20, nc + 100, nc + 400] {
            let c = cut(nd, &fine, &energy, &variation, frames);
            blend_into(&b, &c.weights, &c.kept, &mut approx);
            let (e, a) = (image(&exact), image(&approx));
            let err = e.iter().zip(&a).map(|(x, y)| (x - y).abs()).sum::<f64>()
                / e.iter().map(|x| x.abs()).sum::<f64>();
            if seed == 0 {
                eprintln!(
                    "{frames} frames: relative L1 error {err:.4}, estimated bound {:.4}",
                    c.estimated_error
                );
            }
            // f16 storage rounds coarse frames and their children separately (2^-12 each).
            assert!(
                err <= c.estimated_error + 1e-3,
                "seed {seed}, {frames} frames: error {err} > estimate {}",
                c.estimated_error
            );
        }
        // A budget in error: the cut found meets it, and so does the blend.
        for budget in [0.3, 0.1, 0.03] {
            let c = cut_within_error(nd, &fine, &energy, &variation, budget);
            assert!(
                c.estimated_error <= budget,
                "{budget}: {}",
                c.estimated_error
            );
            blend_into(&b, &c.weights, &c.kept, &mut approx);
            let (e, a) = (image(&exact), image(&approx));
            let err = e.iter().zip(&a).map(|(x, y)| (x - y).abs()).sum::<f64>()
                / e.iter().map(|x| x.abs()).sum::<f64>();
            assert!(
                err <= budget + 1e-3,
                "seed {seed}, budget {budget}: error {err}"
            );
            // Fewer frames would not have met it (the estimate is not strictly monotone, so one
            // frame less is the check, not every smaller cut).
            if c.frames > nc {
                let less = cut(nd, &fine, &energy, &variation, c.frames - 1);
                assert!(
                    less.estimated_error > budget,
                    "seed {seed}, budget {budget}"
                );
            }
        }
    }
}

#[test]
fn sun_path_regions_measure_declination() {
    use relight::bake::FineRegion;
    let path = FineRegion::SunPath {
        latitude_deg: 48.0,
        north_azimuth_deg: 90.0,
        declination_deg: [-23.44, 23.44],
    };
    // Equinox noon at 48° N: the sun 42° up, due south (−y here): on the path.
    let noon = glam::DVec3::new(0.0, -(42f64.to_radians().cos()), 42f64.to_radians().sin());
    assert!(path.distance(noon) < 1e-12);
    // The zenith is at declination 48°: 24.56° beyond the summer solstice's.
    let d = path.distance(glam::DVec3::Z).to_degrees();
    assert!((d - (48.0 - 23.44)).abs() < 1e-9, "{d}");
    let lamp = FineRegion::Toward {
        direction: [0.0, 0.0, 2.0],
        within_deg: 5.0,
    };
    let tilted = glam::DVec3::new(8f64.to_radians().sin(), 0.0, 8f64.to_radians().cos());
    assert!((lamp.distance(tilted).to_degrees() - 3.0).abs() < 1e-9);
    // Nonsense is refused with the value named.
    let bad = FineRegion::SunPath {
        latitude_deg: 100.0,
        north_azimuth_deg: 0.0,
        declination_deg: [0.0, 1.0],
    };
    assert!(bad.check().unwrap_err().contains("100"));
}

#[test]
fn a_fine_level_kept_only_around_the_sun_gives_the_same_cut_for_less() {
    use relight::bake::FineRegion;
    use relight::bundle::{Plane, PlaneSet};
    let dir = tempfile::tempdir().unwrap();
    let probe = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    let sky = "sunny:40:60";
    let env = ProceduralSky::parse(sky).unwrap();
    let full = pipeline(100, 2, Some(4));
    let mut part = pipeline(100, 2, Some(4));
    part.file.bake.fine_where = vec![FineRegion::Toward {
        direction: env.sun.unwrap().direction.to_array(),
        within_deg: 3.0,
    }];
    let bf = common::baked(&full, dir.path(), "full.bundle");
    let bp = common::baked(&part, dir.path(), "part.bundle");
    let (nf, np) = (bf.nested().unwrap(), bp.nested().unwrap());
    assert_eq!(nf.refined_count(), 100);
    let refined = np.refined_count();
    assert!((1..=6).contains(&refined), "{refined} coarse cells refined");
    eprintln!(
        "fine level around the sun only: {refined} of 100 coarse cells, {:.1} MB vs {:.1} MB, {} vs {} rays",
        bp.bytes() as f64 / 1e6,
        bf.bytes() as f64 / 1e6,
        bp.meta().rays,
        bf.meta().rays
    );
    assert!(bp.bytes() < bf.bytes() / 2);
    assert!(bp.meta().rays < bf.meta().rays);
    // Children of unrefined cells store nothing.
    let nc = np.coarse().len();
    for set in [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow] {
        for t in 0..bp.set_layout(set).tiles.len() {
            for f in 0..np.fine().len() as u32 {
                if !np.is_refined(np.parent(f)) {
                    assert!(matches!(bp.plane(set, t, nc + f as usize), Plane::Zero));
                }
            }
        }
    }
    // The cut under that sun: the same shadows as with the fine level everywhere.
    let p = &full;
    let q = Quadrature::new(&env, p.dome.spec().domain, 16_384).unwrap();
    let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
    let white = 1.1 * relight::eval::world::percentile_green(&truth.without_object, 0.99);
    let fine = weights(&probe, nf.fine(), &env, white);
    let score = |b: &Bundle| {
        let nd = b.nested().unwrap();
        let c = cut(nd, &fine, &cell_energy(b), &fine_variation(b), 150);
        let mut sums = BlendSums::default();
        blend_into(b, &c.weights, &c.kept, &mut sums);
        accuracy(b, &sums, &truth)
    };
    // The exact blend of each bundle's finest level lights the object alike: the unrefined parents'
    // frames stand in for their children (a quarter of the rays: within 1 %). (The influence
    // region differs: with fewer rays the unrefined cells find fewer of the faintest far shadows,
    // 16879 vs 17979 pixels here.)
    let total = |b: &Bundle| {
        let (w, kept) = relight::light::every_source(b, &fine);
        let mut sums = BlendSums::default();
        blend_into(b, &w, &kept, &mut sums);
        sums.object.iter().map(|v| f64::from(v[1])).sum::<f64>()
    };
    let (tf, tp) = (total(&bf), total(&bp));
    assert_eq!(bf.header().object_pixels, bp.header().object_pixels);
    assert!((tf - tp).abs() <= 0.01 * tf, "{tf} vs {tp}");
    // An error budget the unrefined cells alone exceed: the best cut there is, flagged by its
    // estimate, and no more frames than the refined children.
    let c = cut_within_error(np, &fine, &cell_energy(&bp), &fine_variation(&bp), 1e-9);
    assert!(c.estimated_error > 1e-9);
    assert!(c.frames <= 100 + refined * 16, "{} frames", c.frames);
    let (a_full, a_part) = (score(&bf), score(&bp));
    eprintln!("cut at 150 frames: everywhere {a_full:?}, around the sun {a_part:?}");
    // The shadows come from the sun's cells, refined in both; the rest of the sky's frames are
    // traced with a quarter of the rays (noise in the sky's soft shadow only).
    assert!(
        a_part.rel_rmse_shadow <= 1.05 * a_full.rel_rmse_shadow,
        "{a_part:?} vs {a_full:?}"
    );
}
