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

/// Issue 13: finer strata only where a shadow edge crosses a cell (its own samples disagree, or
/// a neighbour's differ from its). Against a 16×16 reference, on the cells of influence points
/// whose reference visibility is partial (the penumbra): 2×2 with an 8×8 penumbra pass is about
/// as close as 8×8 everywhere, for a fraction of its rays; plain 2×2 is several times noisier.
/// Away from edges the first pass stands.
#[test]
fn penumbra_strata_cut_the_noise_where_shadows_are() {
    use relight::bake::{cosine_integrals, point_transport};
    let p = common::small_demo();
    let (w, h) = p.camera.size();
    let origin = p.camera.position.as_vec3();
    for cells in [400, 3600] {
        let dome = relight::dome::Dome::new(relight::dome::DomeSpec {
            cells,
            ..p.dome.spec()
        })
        .unwrap();
        let ground = cosine_integrals(&dome, DVec3::Z);
        let (mut e2, mut e8, mut ep, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
        let (mut r2, mut r8, mut rp) = (0u64, 0u64, 0u64);
        let (mut unchanged, mut total) = (0usize, 0usize);
        for k in 0..(800_000 / cells as u64) {
            let (a, b) = unit_pair(hash4(77, k, 0, 0));
            let px = glam::DVec2::new(a * f64::from(w), b * f64::from(h));
            let Some(dir) = p.camera.ray(px) else {
                continue;
            };
            let Some(hit) = p.scene.intersect(origin, dir, true) else {
                continue;
            };
            let t = |s: (u32, Option<u32>), seed| {
                point_transport(&p.scene, &dome, &ground, &hit, s, seed, k, None)
            };
            let coarse = t((2, None), 1);
            if !coarse.influenced {
                continue;
            }
            let reference = t((16, None), 9);
            let fine = t((8, None), 1);
            let adaptive = t((2, Some(8)), 1);
            r2 += coarse.rays;
            r8 += fine.rays;
            rp += adaptive.rays;
            for i in 0..dome.len() {
                let full = FRAC_1_PI
                    * dome.cells()[i]
                        .bounds
                        .clipped_cosine_integral(hit.normal.as_dvec3());
                if full <= 1e-9 {
                    continue;
                }
                let v = |t: &relight::bake::PointTransport| f64::from(t.with_object[i]) / full;
                let r = v(&reference);
                if r > 0.02 && r < 0.98 {
                    n += 1;
                    e2 += (v(&coarse) - r).powi(2);
                    e8 += (v(&fine) - r).powi(2);
                    ep += (v(&adaptive) - r).powi(2);
                }
                total += 1;
                if adaptive.with_object[i] == coarse.with_object[i] {
                    unchanged += 1;
                }
            }
        }
        let rms = |e: f64| (e / n as f64).sqrt();
        let (e2, e8, ep) = (rms(e2), rms(e8), rms(ep));
        let share = rp as f64 / r8 as f64;
        eprintln!(
            "{cells} cells, {n} penumbra cells: RMS visibility error 2x2 {e2:.4}, 8x8 {e8:.4}, \
             2x2 + 8x8 penumbra {ep:.4}; rays {r2} / {r8} / {rp} ({:.2} of 8x8's); {unchanged} \
             of {total} cells unchanged",
            share
        );
        assert!(n > 200 && unchanged > total / 2, "{n} {unchanged} {total}");
        // 8x8 has 16x the samples of 2x2: its error is ~4x smaller; the adaptive pass is the
        // 8x8 grid wherever an edge may be, so within 1.2x of it (measured 1.02x at 400 cells,
        // 1.06x at 3600).
        assert!(ep < 1.2 * e8 && ep < 0.3 * e2, "{cells}: {e2} {e8} {ep}");
        // Rays: measured 0.65 of 8x8's at 400 cells, where most cells an object's cone holds
        // are at its silhouette, and 0.33 at 3600.
        assert!(share < 0.8, "{cells}: {rp} against {r8}");
    }
}
