//! Spherical harmonics and the sampling plan of paper §4: the plan's quadrature is exact for
//! band-limited functions, checked against integrals known in closed form.

use glam::DVec3;
use relight::harmonics::{SamplingPlan, fejer_weights, harmonic_count, real_sh, sh_index};
use relight::rng::{hash4, unit_pair};

/// `∫ Y_a Y_b dω = δ_ab` for every pair with `l < B`, by the plan of band `B`: the plan integrates
/// products of two band-`B` harmonics exactly, so the only error is rounding.
#[test]
fn the_plan_integrates_every_product_of_harmonics_exactly_up_to_band_16() {
    for band in [1u32, 2, 3, 4, 8, 12, 16] {
        let plan = SamplingPlan::driscoll_healy(band);
        assert_eq!(plan.images(), 4 * (band * band) as usize);
        let n = harmonic_count(band);
        let mut gram = vec![0.0f64; n * n];
        let mut y = Vec::new();
        for s in &plan.samples {
            real_sh(band, DVec3::from_array(s.direction), &mut y);
            for a in 0..n {
                for b in 0..n {
                    gram[a * n + b] += s.weight * y[a] * y[b];
                }
            }
        }
        let worst = (0..n * n)
            .map(|i| (gram[i] - if i / n == i % n { 1.0 } else { 0.0 }).abs())
            .fold(0.0, f64::max);
        eprintln!("band {band}: Gram matrix within {worst:e} of the identity");
        // Measured: 8e-15 at B = 16 (rounding). The bound is 1e-5; one band too many
        // breaks it by far (next test).
        assert!(
            worst < 1e-12,
            "band {band}: Gram matrix off identity by {worst:e}"
        );
    }
}

/// A plan is not exact beyond its band: `Y_{2B−1,0}²` (band `2B`) is already off — the test
/// above would catch a plan that is too coarse.
#[test]
fn a_plan_is_not_exact_beyond_its_band() {
    let band = 4;
    let plan = SamplingPlan::driscoll_healy(band);
    let l = 2 * band; // needs band 2B + 1 for its square
    let got = plan.integrate(|d| {
        let mut y = Vec::new();
        real_sh(l + 1, d, &mut y);
        y[sh_index(l, 0)].powi(2)
    });
    assert!((got - 1.0).abs() > 1e-3, "{got}");
}

/// The harmonics themselves against closed forms (`Y_00 = 1/√(4π)`, `Y_10 = √(3/4π) z`,
/// `Y_11 = √(3/4π) x`, `Y_1−1 = √(3/4π) y`, `Y_20 = √(5/16π)(3z² − 1)`, `Y_22 = √(15/16π)(x² − y²)`).
#[test]
fn low_harmonics_have_their_closed_forms() {
    let pi = std::f64::consts::PI;
    let mut y = Vec::new();
    for k in 0..50u64 {
        let (u, v) = unit_pair(hash4(3, k, 0, 0));
        let z = 2.0 * u - 1.0;
        let s = (1.0 - z * z).sqrt();
        let d = DVec3::new(
            s * (std::f64::consts::TAU * v).cos(),
            s * (std::f64::consts::TAU * v).sin(),
            z,
        );
        real_sh(3, d, &mut y);
        let c1 = (3.0 / (4.0 * pi)).sqrt();
        let want = [
            (sh_index(0, 0), 1.0 / (4.0 * pi).sqrt()),
            (sh_index(1, 0), c1 * d.z),
            (sh_index(1, 1), c1 * d.x),
            (sh_index(1, -1), c1 * d.y),
            (
                sh_index(2, 0),
                (5.0 / (16.0 * pi)).sqrt() * (3.0 * d.z * d.z - 1.0),
            ),
            (
                sh_index(2, 2),
                (15.0 / (16.0 * pi)).sqrt() * (d.x * d.x - d.y * d.y),
            ),
        ];
        for (i, w) in want {
            assert!((y[i] - w).abs() < 1e-12, "index {i}: {} vs {w}", y[i]);
        }
    }
}

/// A random band-limited function's SH coefficients come back from its values at the plan's
/// samples within 1e-5 (the bound), up to band 16.
#[test]
fn projection_recovers_a_band_limited_function() {
    for band in [2u32, 8, 16] {
        let plan = SamplingPlan::driscoll_healy(band);
        let n = harmonic_count(band);
        let coeffs: Vec<f64> = (0..n)
            .map(|i| unit_pair(hash4(9, u64::from(band), i as u64, 0)).0 - 0.5)
            .collect();
        let mut y = Vec::new();
        let values: Vec<f64> = plan
            .samples
            .iter()
            .map(|s| {
                real_sh(band, DVec3::from_array(s.direction), &mut y);
                y.iter().zip(&coeffs).map(|(a, b)| a * b).sum()
            })
            .collect();
        let got = plan.project(&values);
        let worst = got
            .iter()
            .zip(&coeffs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "band {band}: {worst:e}");
    }
}

/// Fejér's first rule integrates polynomials below its node count exactly, and its weights sum
/// to the interval's length.
#[test]
fn fejer_weights_integrate_polynomials_exactly() {
    for n in [2usize, 5, 8, 32] {
        let w = fejer_weights(n);
        for deg in 0..n {
            let got: f64 = w
                .iter()
                .enumerate()
                .map(|(j, wj)| {
                    let x = (std::f64::consts::PI * (2 * j + 1) as f64 / (2 * n) as f64).cos();
                    wj * x.powi(deg as i32)
                })
                .sum();
            let want = if deg % 2 == 0 {
                2.0 / (deg as f64 + 1.0)
            } else {
                0.0
            };
            assert!(
                (got - want).abs() < 1e-12,
                "n {n}, x^{deg}: {got} vs {want}"
            );
        }
    }
}

/// `relight sample plan`: the count and the weights a user reads, and a clear error for a bad band.
#[test]
fn sample_plan_prints_the_plan_and_refuses_a_bad_band() {
    use assert_cmd::Command;
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("plan.json");
    let out = Command::cargo_bin("relight")
        .unwrap()
        .args(["sample", "plan", "--band", "3", "--json"])
        .arg(&json)
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    assert!(
        stdout.contains("9 harmonic images from 36 images"),
        "{stdout}"
    );
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let samples = plan["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 36);
    let total: f64 = samples.iter().map(|s| s["weight"].as_f64().unwrap()).sum();
    assert!(
        (total - 4.0 * std::f64::consts::PI).abs() < 1e-12,
        "{total}"
    );
    let err = Command::cargo_bin("relight")
        .unwrap()
        .args(["sample", "plan", "--band", "0"])
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(
        stderr.contains("--band 0") && stderr.contains("1..=64"),
        "{stderr}"
    );
}

mod common;

/// Harmonic images projected from a bundle's cells: `Σ_lm L_lm H_lm` (the harmonic images made
/// explicitly, one reference blend each) equals the blend with [`band_limited_weights`]; the
/// cell means of the harmonics integrate to the closed forms; and the band-limited light tends to
/// the cells' as the band grows.
#[test]
fn harmonic_images_from_the_cells_relight_as_the_band_limited_light() {
    use relight::blend::reference::weighted_sum;
    use relight::bundle::PlaneSet;
    use relight::harmonics::{CellHarmonics, band_limited_weights};
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let b = common::baked(&p, dir.path(), "h.bundle");
    let ch = CellHarmonics::new(&p.dome, 3, 8);
    let h = harmonic_count(3);
    // ∫_hemisphere Y_00 = √π, ∫ Y_10 = √(3/4π)·π (the midpoint rule is exact in z per column).
    let integral = |k: usize| -> f64 {
        (0..p.dome.len())
            .map(|i| ch.solid_angles[i] * ch.means[i * h + k])
            .sum()
    };
    let pi = std::f64::consts::PI;
    assert!((integral(sh_index(0, 0)) - pi.sqrt()).abs() < 1e-12);
    assert!((integral(sh_index(1, 0)) - (3.0 / (4.0 * pi)).sqrt() * pi).abs() < 1e-9);
    // A warm sky brighter towards +x and the zenith.
    let r: Vec<glam::Vec3> = p
        .dome
        .cells()
        .iter()
        .map(|c| glam::Vec3::new(1.2 + c.centre.x, 1.0, 0.8) * (0.3 + c.centre.z))
        .collect();
    let l = ch.light_coefficients(&r);
    let mut explicit = vec![DVec3::ZERO; b.set_layout(PlaneSet::Object).len()];
    for (k, lk) in l.iter().enumerate() {
        let ybar: Vec<glam::Vec3> = (0..p.dome.len())
            .map(|i| glam::Vec3::splat(ch.means[i * h + k] as f32))
            .collect();
        let hk = weighted_sum(&b, PlaneSet::Object, &ybar);
        for (e, v) in explicit.iter_mut().zip(&hk) {
            *e += *lk * *v;
        }
    }
    let w = band_limited_weights(&ch, &r);
    let via_weights = weighted_sum(&b, PlaneSet::Object, &w);
    let scale = via_weights
        .iter()
        .map(|v| v.max_element())
        .fold(0.0, f64::max);
    for (a, c) in explicit.iter().zip(&via_weights) {
        // f32 weights (r', ȳ) against f64 sums: 1e-6 of the largest value.
        assert!((*a - *c).abs().max_element() <= 1e-6 * scale, "{a} vs {c}");
    }
    // Towards the cells' own blend as the band grows.
    let full = weighted_sum(&b, PlaneSet::Object, &r);
    let err = |band: u32| -> f64 {
        let ch = CellHarmonics::new(&p.dome, band, 8);
        let got = weighted_sum(&b, PlaneSet::Object, &band_limited_weights(&ch, &r));
        let (num, den) = got.iter().zip(&full).fold((0.0, 0.0), |(n, d), (g, f)| {
            (n + (*g - *f).length_squared(), d + f.length_squared())
        });
        (num / den).sqrt()
    };
    let e: Vec<f64> = [2, 4, 8, 16].iter().map(|&bd| err(bd)).collect();
    eprintln!("band-limited against the cells: {e:?}");
    // Measured [0.094, 0.018, 0.0090, 0.0050]: each doubling of the band cuts it 1.8× or more
    // (bound: 0.8× per step); at 16 bands 0.5 % (bound 1 %). A light that kept its band, or
    // coefficients from the wrong cells, would not fall so.
    for k in 1..e.len() {
        assert!(e[k] < 0.8 * e[k - 1], "{e:?}");
    }
    assert!(e[3] < 0.01, "{e:?}");
}

/// `relight bench harmonics --quick` end to end on one sky: rows with the fields, the
/// diffuse object's error falls with the band, the glossy object needs more bands than the
/// diffuse one, and extended sources alias less than point lights where its lobe exceeds the band.
#[test]
fn the_harmonics_bench_runs_end_to_end() {
    let rows = common::bench_rows(&[
        "bench",
        "harmonics",
        "--quick",
        "--sky",
        "overcast",
        "--bands",
        "2,8",
        "--truth-cells",
        "4096",
        "--rig-bands",
        "2",
        "--windows",
        "none,hann",
    ]);
    // Diffuse: the cells and bands 2 and 8 (3), the rig's point and ELS at band 2 under two
    // windows (4); glossy: the cells (1) and the same 4.
    assert_eq!(rows.len(), 12, "{rows:?}");
    for r in &rows {
        for f in [
            "object",
            "sky",
            "source",
            "window",
            "band",
            "images",
            "rel_rmse_object",
        ] {
            assert!(r.get(f).is_some(), "{f} missing in {r}");
        }
    }
    let row = |object: &str, source: &str, window: &str, band: u64| {
        rows.iter()
            .find(|r| {
                r["object"] == object
                    && r["source"] == source
                    && r["window"] == window
                    && r["band"] == band
            })
            .unwrap_or_else(|| panic!("no {object} {source} {window} {band} row in {rows:?}"))
    };
    let e = |object, source, window, band| {
        row(object, source, window, band)["rel_rmse_object"]
            .as_f64()
            .unwrap()
    };
    // Measured 6.9 % at band 2, 1.3 % at band 8 (overcast, 640x480 and 160x120 alike).
    let (b2, b8) = (
        e("diffuse", "cells", "none", 2),
        e("diffuse", "cells", "none", 8),
    );
    assert!(b8 < 0.5 * b2, "{b2} vs {b8}");
    assert_eq!(row("diffuse", "cells", "none", 8)["harmonic_images"], 64);
    assert_eq!(row("glossy", "els", "none", 2)["images"], 16);
    // The glossy lobe is far from band 2: measured 81.5 % against the diffuse object's 7 %.
    let (glossy, diffuse) = (
        e("glossy", "point", "none", 2),
        e("diffuse", "point", "none", 2),
    );
    assert!(glossy > 3.0 * diffuse, "{glossy} vs {diffuse}");
    // Point lights alias the lobe, extended sources (caps of 45°) far less: measured 27.8 %
    // against 81.5 %.
    let els = e("glossy", "els", "none", 2);
    assert!(els < 0.6 * glossy, "{els} vs {glossy}");
}

/// The simulated rig's harmonic images (point lights at the plan's 4B² directions) relight the
/// object as the harmonic images projected from the bundle's cell frames do, within the sampling
/// error of each; extended sources' eigenvalues match Funk–Hecke by direct integration.
#[test]
fn rig_harmonic_images_match_those_projected_from_the_cells() {
    use relight::blend::reference::weighted_sum;
    use relight::bundle::PlaneSet;
    use relight::eval::rig::{Rig, cap_eigenvalues, harmonic_images, relight};
    use relight::harmonics::{CellHarmonics, band_limited_weights};
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let b = common::baked(&p, dir.path(), "rig.bundle");
    let band = 4;
    let plan = SamplingPlan::driscoll_healy(band);
    let pixels = b.region().object.pixels.clone();
    let rig = Rig::new(&p.camera, &p.scene, &pixels);
    let images: Vec<_> = plan
        .samples
        .iter()
        .map(|s| rig.point_image(DVec3::from_array(s.direction)))
        .collect();
    let h = harmonic_images(&plan, &images, &[1.0; 4]);
    // A smooth warm sky over the cells.
    let r: Vec<glam::Vec3> = p
        .dome
        .cells()
        .iter()
        .map(|c| glam::Vec3::new(1.2 + c.centre.x, 1.0, 0.8) * (0.3 + c.centre.z))
        .collect();
    let ch = CellHarmonics::new(&p.dome, band, 8);
    let from_rig = relight(&h, &ch.light_coefficients(&r));
    let from_cells = weighted_sum(&b, PlaneSet::Object, &band_limited_weights(&ch, &r));
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (k, (g, c)) in from_rig.iter().zip(&from_cells).enumerate() {
        let a = b.albedo(false, k);
        for i in 0..3 {
            let want = c[i] * f64::from(a[i]);
            num += (f64::from(g[i]) - want).powi(2);
            den += want * want;
        }
    }
    let rel = (num / den).sqrt();
    eprintln!("rig against cells, band {band}: {rel:.4}");
    // Measured 0.025: the point-light plan aliases (shadow edges and the horizon are not band
    // 4) and the cells are 5.7° wide; bound 2.4× that. Rig images missing their albedo (0.3–0.8)
    // or a harmonic with the wrong sign would be off by tens of percent.
    assert!(rel < 0.06, "{rel}");
    // Funk–Hecke against a direct integral of the normalized cap against P_l.
    let radius = 0.4f64;
    let lam = cap_eigenvalues(radius, 6);
    for (l, want) in lam.iter().enumerate() {
        let n = 20_000;
        let (x0, mut sum) = (radius.cos(), 0.0);
        for k in 0..n {
            let t = x0 + (1.0 - x0) * (k as f64 + 0.5) / n as f64;
            let (mut p0, mut p1) = (1.0, t);
            let pl = if l == 0 {
                1.0
            } else {
                for m in 1..l {
                    let m = m as f64;
                    let next = ((2.0 * m + 1.0) * t * p1 - m * p0) / (m + 1.0);
                    p0 = p1;
                    p1 = next;
                }
                p1
            };
            sum += pl * (1.0 - x0) / n as f64;
        }
        let got = std::f64::consts::TAU * sum / (std::f64::consts::TAU * (1.0 - x0));
        assert!((got - want).abs() < 1e-6, "l = {l}: {got} vs {want}");
    }
}

/// `relight sample rig` then `relight sample harmonics`: images written by the rig, read back in
/// the plan's order, give the harmonic images the rig's own sums give (the first, `H_0_0`, read
/// back from the EXR); a wrong image count is refused with the plan's count.
#[test]
fn sample_rig_then_harmonics_from_the_files() {
    use assert_cmd::Command;
    use relight::eval::rig::{Rig, harmonic_images};
    let dir = tempfile::tempdir().unwrap();
    let pipeline = common::write(dir.path(), "small.toml", &common::small_demo_text());
    let images = dir.path().join("rig");
    Command::cargo_bin("relight")
        .unwrap()
        .args(["sample", "rig"])
        .arg(&pipeline)
        .args(["--band", "2", "-o"])
        .arg(&images)
        .assert()
        .success();
    let out = dir.path().join("object.harm.exr");
    Command::cargo_bin("relight")
        .unwrap()
        .args(["sample", "harmonics"])
        .arg(&images)
        .args(["--band", "2", "-o"])
        .arg(&out)
        .assert()
        .success();
    let (w, h, h00) = relight::image_io::read_exr_rgb(&out).unwrap();
    let p = common::small_demo();
    assert_eq!((w as u32, h as u32), p.camera.size());
    let plan = SamplingPlan::driscoll_healy(2);
    // The rig keeps the object's pixels (zero elsewhere).
    let pixels = Rig::object_pixels(&p.camera, &p.scene);
    assert!(
        pixels.len() > 500 && pixels.len() < w * h / 4,
        "{}",
        pixels.len()
    );
    let rig = Rig::new(&p.camera, &p.scene, &pixels);
    let imgs: Vec<_> = plan
        .samples
        .iter()
        .map(|s| rig.point_image(DVec3::from_array(s.direction)))
        .collect();
    let mut want = vec![[0.0f64; 3]; w * h];
    for (&px, v) in pixels
        .iter()
        .zip(&harmonic_images(&plan, &imgs, &[1.0, 1.0])[0])
    {
        want[px as usize] = *v;
    }
    let scale = want.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.0);
    for (g, w) in h00.iter().zip(&want) {
        for c in 0..3 {
            // f32 in the files against f64 sums: 1e-6 of the largest value.
            assert!(
                (f64::from(g[c]) - w[c]).abs() <= 1e-6 * scale,
                "{g:?} vs {w:?}"
            );
        }
    }
    let err = Command::cargo_bin("relight")
        .unwrap()
        .args(["sample", "harmonics"])
        .arg(&images)
        .args(["--band", "3", "-o"])
        .arg(&out)
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(
        stderr.contains("16 images given") && stderr.contains("takes 36"),
        "{stderr}"
    );
}

/// The bundle projected on the harmonics ([`relight::harmonics::HarmonicFrames`]) blends as the
/// plain reference blend of the bundle under the band-limited light's cell weights: the same
/// `Σ_lm L_lm H_lm` by linearity, computed from B² dense frames instead of the cells.
#[test]
fn harmonic_frames_blend_as_the_band_limited_cells() {
    use relight::blend::BlendSums;
    use relight::blend::reference::weighted_sum;
    use relight::bundle::PlaneSet;
    use relight::harmonics::{CellHarmonics, HarmonicFrames, band_limited_weights};
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let b = common::baked(&p, dir.path(), "frames.bundle");
    let band = 6;
    let ch = CellHarmonics::new(&p.dome, band, 8);
    let frames = HarmonicFrames::project(&b, ch.clone());
    let r: Vec<glam::Vec3> = p
        .dome
        .cells()
        .iter()
        .map(|c| glam::Vec3::new(1.2 + c.centre.x, 1.0, 0.8) * (0.3 + c.centre.z))
        .collect();
    let mut sums = BlendSums::default();
    let bytes = frames.blend_into(&r, &mut sums);
    let w = band_limited_weights(&ch, &r);
    for (set, got) in [
        (PlaneSet::Object, &sums.object),
        (PlaneSet::Unshadowed, &sums.unshadowed),
        (PlaneSet::Shadow, &sums.shadow),
    ] {
        let want = weighted_sum(&b, set, &w);
        assert_eq!(got.len(), want.len());
        let scale = want
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0, f64::max);
        assert!(scale > 0.0);
        for (g, w) in got.iter().zip(&want) {
            for c in 0..3 {
                // f32 frames and sums of 400 × 36 products against f64: 1e-5 of the largest
                // value (a harmonic off by a sign or a wrong ȳ row is off by tenths).
                assert!(
                    (f64::from(g[c]) - w[c]).abs() <= 1e-5 * scale,
                    "{set:?}: {g:?} vs {w:?}"
                );
            }
        }
    }
    // B² values per pixel of the three sets, 4 bytes each.
    let px = b.region().object.len() + 2 * b.region().influence.len();
    assert_eq!(bytes, (4 * 36 * px) as u64);
}
