//! The bake against independent computations: analytic irradiance, the truth renderer (linearity),
//! determinism, and the region's claims.

mod common;

use glam::{DVec3, Vec3};
use relight::bake::PixelClass;
use relight::blend::reference::blend;
use relight::bundle::{BAKE_SECONDS_AT, Bundle, PlaneSet};
use relight::config::Pipeline;
use relight::env::CellsEnv;
use relight::eval::truth::render_truth;
use relight::rng::{hash4, unit_pair};
use std::f64::consts::FRAC_1_PI;
use std::path::{Path, PathBuf};

fn bake_to(p: &Pipeline, dir: &Path, name: &str) -> (PathBuf, f64) {
    let path = dir.join(name);
    let (frames, _) = relight::cache::bake_to(p, &path, &|_| {}).expect("bake");
    (path, frames.seconds)
}

/// `∫_cell cos θ dω` by brute force in (θ, φ): independent of the bake's closed form.
fn cell_irradiance(b: &relight::dome::CellBounds) -> f64 {
    let (t0, t1) = (b.z_top.acos(), b.z_bottom.acos());
    let m = 400;
    let mut s = 0.0;
    for a in 0..m {
        let t = t0 + (t1 - t0) * (a as f64 + 0.5) / m as f64;
        s += t.cos() * t.sin() * (t1 - t0) / m as f64;
    }
    s * b.phi_width
}

#[test]
fn unoccluded_ground_matches_the_analytic_irradiance() {
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = bake_to(&p, dir.path(), "a.bundle");
    let b = Bundle::open(&path).unwrap();
    // Without the object nothing occludes the ground (the demo has no proxies): every S_i of every
    // influence pixel is ρ/π ∫_cell cos θ dω.
    let expected: Vec<f64> = b
        .dome()
        .cells()
        .iter()
        .map(|c| FRAC_1_PI * cell_irradiance(&c.bounds))
        .collect();
    let set = PlaneSet::Unshadowed;
    let mut worst: f64 = 0.0;
    for (t, tile) in b.set_layout(set).tiles.iter().enumerate() {
        for j in (0..tile.len()).step_by(37) {
            for (i, e) in expected.iter().enumerate() {
                let got = f64::from(b.plane(set, t, i).get(j));
                worst = worst.max((got - e).abs() / e);
            }
        }
    }
    eprintln!("worst relative error of unoccluded ground transport: {worst:.2e}");
    // Measured 6.0e-8 (f32 rounding of the stored sums); 1e-6 is 16× that. A missing cosine, a
    // wrong solid angle or an off-by-one cell would each be ≥ 1e-3.
    assert!(worst < 1e-6, "worst relative error {worst}");
}

#[test]
fn blended_bundle_equals_truth_under_piecewise_constant_light() {
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = bake_to(&p, dir.path(), "a.bundle");
    let b = Bundle::open(&path).unwrap();
    // Random positive radiance per cell, coloured.
    let weights: Vec<Vec3> = (0..b.dome().len())
        .map(|i| {
            let (u, v) = unit_pair(hash4(77, i as u64, 0, 0));
            Vec3::new(0.2 + u as f32, 0.2 + v as f32, 0.2 + (u * v) as f32)
        })
        .collect();
    let env = CellsEnv::new(b.dome().clone(), weights.clone());
    let truth = render_truth(
        &p.camera,
        &p.scene,
        &env,
        p.dome.spec().domain,
        65_536,
        &|_| {},
    )
    .unwrap();
    let blended = blend(&b, &weights);
    let rel_rmse = |pairs: &mut dyn Iterator<Item = ([f32; 3], [f32; 3])>| {
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (a, t) in pairs {
            for c in 0..3 {
                num += (f64::from(a[c]) - f64::from(t[c])).powi(2);
                den += f64::from(t[c]).powi(2);
            }
        }
        (num / den).sqrt()
    };
    let region = b.region();
    let pick =
        |pixels: &[u32], blended: &[[f32; 3]], truth: &[[f32; 3]]| -> Vec<([f32; 3], [f32; 3])> {
            pixels
                .iter()
                .zip(blended)
                .map(|(&px, a)| (*a, truth[px as usize]))
                .collect()
        };
    let mut with = pick(&region.object.pixels, &blended.object, &truth.with_object);
    with.extend(pick(
        &region.influence.pixels,
        &blended.influence_with,
        &truth.with_object,
    ));
    let without = pick(
        &region.influence.pixels,
        &blended.influence_without,
        &truth.without_object,
    );
    let o = rel_rmse(&mut with.into_iter());
    let s = rel_rmse(&mut without.into_iter());
    eprintln!("relative RMSE over the region: with object {o:.2e}, without {s:.2e}");
    // Measured 5.3e-4 and 5.1e-5: the bake's 4 × 4 strata against the truth's 16 384 directions
    // (both seeded, so the figures are repeatable); the bounds are twice and four times that.
    assert!(o <= 1.1e-3, "Σ r_i O_i vs truth: {o}");
    assert!(s <= 2e-4, "Σ r_i S_i vs truth: {s}");
    // The trade bench's metrics (object radiance; shadow ratio over the shadowed ground) agree
    // to the same order: the same sums, scored another way.
    let mut sums = relight::blend::BlendSums::default();
    let all: Vec<u32> = (0..b.dome().len() as u32).collect();
    relight::blend::tiled::blend_into(&b, &weights, &all, &mut sums);
    let a = relight::eval::accuracy::accuracy(&b, &sums, &truth);
    eprintln!("{a:?}");
    assert!(a.shadow_pixels > 1000, "{a:?}");
    // Measured 7.4e-4 and 7.1e-4; bounds twice that.
    assert!(a.rel_rmse_object <= 1.5e-3, "{a:?}");
    assert!(a.rel_rmse_shadow <= 1.5e-3, "{a:?}");
}

#[test]
fn same_input_and_seed_give_the_same_bytes() {
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = bake_to(&p, dir.path(), "a.bundle");
    let (b, _) = bake_to(&p, dir.path(), "b.bundle");
    let (mut x, mut y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert_eq!(x.len(), y.len());
    // The bake's duration is the one field outside the content (documented in docs/bundle.md).
    x[BAKE_SECONDS_AT..BAKE_SECONDS_AT + 8].fill(0);
    y[BAKE_SECONDS_AT..BAKE_SECONDS_AT + 8].fill(0);
    assert!(x == y, "two bakes of the same input differ");
    // Another seed changes the jitter, hence the bytes.
    let other = Pipeline::from_str(
        &common::Fixture::small_demo().set("bake.seed", 2).text(),
        Path::new("tests/small-demo.toml"),
    )
    .unwrap();
    let (c, _) = bake_to(&other, dir.path(), "c.bundle");
    assert_ne!(std::fs::read(c).unwrap()[128..], x[128..]);
}

#[test]
fn the_region_holds_what_the_object_changes_and_nothing_else() {
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = bake_to(&p, dir.path(), "a.bundle");
    let b = Bundle::open(&path).unwrap();
    let h = b.header();
    // Object pixels store O only: the S and D sets are exactly the influence pixels.
    assert_eq!(
        b.set_layout(PlaneSet::Unshadowed).len(),
        h.influence_pixels as usize
    );
    assert_eq!(
        b.set_layout(PlaneSet::Object).len(),
        h.object_pixels as usize
    );
    // Nothing is stored where nothing varies: the unoccluded ground's S planes are constants, and the
    // object's effect D is zero on most (tile, cell) planes.
    assert_eq!(b.stored_bytes(PlaneSet::Unshadowed), 0);
    let dense_d =
        b.stored_bytes(PlaneSet::Shadow) as f64 / (h.influence_pixels as f64 * 400.0 * 2.0);
    eprintln!(
        "object effect D stored densely for {:.1}% of influence (pixel, cell) pairs",
        100.0 * dense_d
    );
    assert!(dense_d < 0.5, "{dense_d}");
    // Every pixel that sees the object is an object pixel (compare with a plain ray cast).
    let origin = p.camera.position.as_vec3();
    let (w, ht) = p.camera.size();
    let mut outside = Vec::new();
    for y in 0..ht {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let dir = p
                .camera
                .ray(glam::DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5))
                .unwrap();
            let hit = p.scene.intersect(origin, dir, true);
            let is_object = matches!(
                hit.map(|h| h.kind),
                Some(relight::scene::SurfaceKind::Object(_))
            );
            assert_eq!(
                is_object,
                b.class_map()[i] == PixelClass::Object as u8,
                "pixel {x},{y}"
            );
            if b.class_map()[i] == PixelClass::Outside as u8 {
                outside.push(i);
            }
        }
    }
    // Outside the region the object changes nothing that the truth renderer (an independent
    // quadrature) can see beyond 1e-3 of the pixel, under uniform light from the whole dome.
    let env = CellsEnv::new(b.dome().clone(), vec![Vec3::ONE; 400]);
    let truth = render_truth(
        &p.camera,
        &p.scene,
        &env,
        p.dome.spec().domain,
        16_384,
        &|_| {},
    )
    .unwrap();
    let worst = outside
        .iter()
        .map(|&i| {
            let (a, s) = (
                DVec3::from(truth.with_object[i].map(f64::from)),
                DVec3::from(truth.without_object[i].map(f64::from)),
            );
            if s.y > 0.0 {
                ((a - s).y / s.y).abs()
            } else {
                0.0
            }
        })
        .fold(0.0f64, f64::max);
    eprintln!(
        "{} pixels outside the region; worst change there {worst:.2e}",
        outside.len()
    );
    // Measured 6.3e-5 (the truth quadrature's own noise: the object there changes nothing);
    // the bound is 4× that. A region cut too tight would leave a shadow edge of ≥ 1e-2 outside.
    assert!(
        worst < 2.5e-4,
        "the object changes an outside pixel by {worst}"
    );
}
