//! A glossy object (paper §4) as a user brings one in: `relight sample rig` photographs it under
//! the plan's point lights, `relight sample harmonics` makes its harmonic images, and the
//! pipeline's `[object] harmonics` relights it from them while the bundle gives its shadows.

mod common;

use assert_cmd::Command;
use glam::DVec3;
use relight::config::Pipeline;
use relight::env::open_environment;
use relight::eval::bounces::cell_radiance;
use relight::eval::rig::{Rig, harmonic_images, relight};
use relight::eval::truth::{Quadrature, render_with};
use relight::harmonics::{ObjectHarmonics, SamplingPlan};
use std::path::Path;

/// The ball and the ring of the small demo glossy: a metal-like lobe of roughness 0.15 taking
/// 70 % of the reflection (the diffuse lobe keeps 30 % of their albedo).
const LOBE: &str = "{ roughness = 0.15, f0 = [0.9, 0.85, 0.8], weight = 0.7 }";

fn glossy_demo() -> common::Fixture {
    common::Fixture::small_demo()
        .add_toml("scene.object.ball.specular", LOBE)
        .add_toml("scene.object.ring.specular", LOBE)
}

/// Band of the rig in these tests: 4B² = 144 captures.
const BAND: u32 = 6;

fn sample(dir: &Path, pipeline: &Path) -> std::path::PathBuf {
    let rig = dir.join("rig");
    Command::cargo_bin("relight")
        .unwrap()
        .args(["sample", "rig"])
        .arg(pipeline)
        .args(["--band", &BAND.to_string(), "-o"])
        .arg(&rig)
        .assert()
        .success();
    let out = dir.join("object.harm.exr");
    Command::cargo_bin("relight")
        .unwrap()
        .args(["sample", "harmonics"])
        .arg(&rig)
        .args(["--band", &BAND.to_string(), "-o"])
        .arg(&out)
        .assert()
        .success();
    out
}

/// The harmonics file read back relights the object exactly as the rig's own sums do (signed
/// values survive the file), and under a sky it shows the glossy object the truth renderer
/// draws far better than the bundle's diffuse `O_i` can.
#[test]
fn a_harmonic_image_object_relights_the_glossy_object() {
    let dir = tempfile::tempdir().unwrap();
    let text = glossy_demo().text();
    let pipeline = common::write(dir.path(), "glossy.toml", &text);
    let file = sample(dir.path(), &pipeline);
    let p = Pipeline::from_str(&text, &pipeline).unwrap();
    assert!(p.scene.is_glossy());
    let pixels = Rig::object_pixels(&p.camera, &p.scene);
    let h = ObjectHarmonics::load(&file, &p.dome, &pixels, p.camera.size()).unwrap();
    assert_eq!(h.band(), BAND);
    assert_eq!(h.pixels(), pixels.len());
    // The pipeline keeps the object's pixels in the bundle's storage order, not raster order:
    // the same file for the pixels reversed relights each pixel as before.
    let reversed: Vec<u32> = pixels.iter().rev().copied().collect();
    let hr = ObjectHarmonics::load(&file, &p.dome, &reversed, p.camera.size()).unwrap();
    // The rig's sums in f64, independently of the file and of `ObjectHarmonics`.
    let plan = SamplingPlan::driscoll_healy(BAND);
    let rig = Rig::new(&p.camera, &p.scene, &pixels);
    let images: Vec<_> = plan
        .samples
        .iter()
        .map(|s| rig.point_image(DVec3::from_array(s.direction)))
        .collect();
    let sums = harmonic_images(&plan, &images, &vec![1.0; BAND as usize]);
    let negative = sums
        .iter()
        .flatten()
        .flatten()
        .filter(|v| **v < 0.0)
        .count();
    assert!(
        negative > 1000,
        "only {negative} negative values: the test needs signed ones"
    );
    let env = open_environment("overcast").unwrap();
    let r = cell_radiance(env.as_ref(), &p.dome);
    let l = relight::harmonics::CellHarmonics::new(&p.dome, BAND, 8).light_coefficients(&r);
    let want = relight(&sums, &l);
    let mut got = Vec::new();
    h.relight_into(&r, &mut got);
    let mut got_reversed = Vec::new();
    hr.relight_into(&r, &mut got_reversed);
    for (k, g) in got_reversed.iter().enumerate() {
        assert_eq!(
            *g,
            got[pixels.len() - 1 - k],
            "pixel {k} of the reversed order"
        );
    }
    let scale = want.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
    for (g, w) in got.iter().zip(&want) {
        for c in 0..3 {
            // f32 in the file and in the sum of 36 terms: 1e-5 of the largest value. A reader
            // that clamped the negative harmonics at 0 is off by a tenth of it.
            assert!((g[c] - w[c]).abs() <= 1e-5 * scale, "{g:?} vs {w:?}");
        }
    }
    // Against the truth renderer's glossy object under the same sky.
    let q = Quadrature::new(env.as_ref(), relight::dome::Domain::UpperHemisphere, 16_384).unwrap();
    let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
    let diffuse = Pipeline::from_str(&common::small_demo_text(), &pipeline).unwrap();
    let diffuse_truth = render_with(&diffuse.camera, &diffuse.scene, &q, &|_| {});
    let rel = |img: &dyn Fn(usize) -> [f32; 3]| {
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (k, &px) in pixels.iter().enumerate() {
            let t = truth.with_object[px as usize];
            let g = img(k);
            for c in 0..3 {
                num += f64::from(g[c] - t[c]).powi(2);
                den += f64::from(t[c]).powi(2);
            }
        }
        (num / den).sqrt()
    };
    let harmonic = rel(&|k| got[k]);
    let lambertian = rel(&|k| diffuse_truth.with_object[pixels[k] as usize]);
    eprintln!(
        "glossy object under overcast: harmonic images (band {BAND}) {:.2} %, the diffuse \
         object {:.2} %",
        100.0 * harmonic,
        100.0 * lambertian
    );
    // Measured 11.2 % against 43.8 %: the diffuse object lacks the lobe's sheen, and band 6
    // aliases a lobe of roughness 0.15 (the bench's glossy rows keep falling with the band).
    // Bounds: 1.6× the harmonic error, and a third of the diffuse one (measured 3.9×).
    assert!(harmonic < 0.18, "{harmonic}");
    assert!(harmonic < lambertian / 3.0, "{harmonic} vs {lambertian}");
}

/// `relight run` of the glossy pipeline with `[object] harmonics`: it bakes the shadows (the
/// glossy parts by their albedo), relights the object from the file, and its frames differ from
/// the plain demo's on the object only; without the harmonics the bake refuses the glossy parts
/// and says what to do; combinations it cannot honour are refused.
#[test]
fn run_composites_the_harmonic_image_object() {
    let dir = tempfile::tempdir().unwrap();
    let glossy = common::write(dir.path(), "glossy.toml", &glossy_demo().text());
    sample(dir.path(), &glossy);
    let run = |name: &str, fixture: common::Fixture| {
        let text = fixture
            .set_toml(
                "run.sink",
                &format!("{{ kind = \"png\", dir = \"{name}\" }}"),
            )
            .set("run.policy", "lossless")
            .text();
        std::fs::write(dir.path().join(format!("{name}.toml")), text).unwrap();
        Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir.path())
            .args(["run", &format!("{name}.toml"), "--frames", "12"])
            .assert()
    };
    let out = run(
        "sampled",
        glossy_demo().add_toml("object", "{ harmonics = \"object.harm.exr\" }"),
    )
    .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(
        stderr.contains("36 harmonic images (band 6, window none)"),
        "{stderr}"
    );
    run("plain", common::Fixture::small_demo()).success();
    let p = common::small_demo();
    let object: std::collections::HashSet<u32> = Rig::object_pixels(&p.camera, &p.scene)
        .into_iter()
        .collect();
    let mut frames: Vec<_> = std::fs::read_dir(dir.path().join("sampled"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    frames.sort();
    assert!(frames.len() >= 10, "{frames:?}");
    for f in &frames[frames.len() - 3..] {
        let a = image::open(dir.path().join("plain").join(f))
            .unwrap()
            .to_rgb8();
        let b = image::open(dir.path().join("sampled").join(f))
            .unwrap()
            .to_rgb8();
        let (mut changed, mut brighter) = (0usize, 0usize);
        for (i, (pa, pb)) in a.pixels().zip(b.pixels()).enumerate() {
            if pa != pb {
                assert!(
                    object.contains(&(i as u32)),
                    "{f:?}: pixel {i} off the object changed"
                );
                changed += 1;
                brighter += usize::from(
                    pb.0.iter().map(|&v| u32::from(v)).sum::<u32>()
                        > pa.0.iter().map(|&v| u32::from(v)).sum::<u32>() + 30,
                );
            }
        }
        // The lobe reflects 0.8–0.9 of the sky towards grazing views where the diffuse
        // object shows 0.3 of its albedo: much of the object changes, and some of it brightens.
        assert!(
            changed > object.len() / 2,
            "{f:?}: {changed} of {} changed",
            object.len()
        );
        assert!(brighter > 50, "{f:?}: {brighter} brighter");
    }
    // Without [object] harmonics the glossy parts cannot be baked.
    let err = run("refused", glossy_demo()).failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(
        stderr.contains("specular lobe")
            && stderr.contains("relight sample rig")
            && stderr.contains("[object] harmonics"),
        "{stderr}"
    );
    // With the sun as a source of its own the object gets the sun through its harmonics
    // (`L ΔΩ Y_lm(ω)`), its shadows from the disk's frames.
    let out = run(
        "sun",
        glossy_demo()
            .add_toml("object", "{ harmonics = \"object.harm.exr\" }")
            .add_toml("run.sun", "{ retrace-deg = 0.1 }"),
    )
    .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(
        stderr.contains("harmonic images") && stderr.contains("sun:"),
        "{stderr}"
    );
    let lit = |name: &str| -> f64 {
        let f = frames.last().unwrap();
        let img = image::open(dir.path().join(name).join(f))
            .unwrap()
            .to_rgb8();
        let sum: f64 = object
            .iter()
            .map(|&i| {
                let k = 3 * i as usize;
                img.as_raw()[k..k + 3]
                    .iter()
                    .map(|&v| f64::from(v))
                    .sum::<f64>()
            })
            .sum();
        sum / object.len() as f64
    };
    // The same sky either way, the sun in the cells or beside them: the object's mean within a
    // tenth (measured 404.9 against 408.3, 0.8 %). Dropping the sun's light from the object
    // would darken it by the sun's share of the light, the most of it under this day's sky.
    let (with_sun, without) = (lit("sun"), lit("sampled"));
    eprintln!("object's mean code sum: {with_sun:.1} with [run] sun, {without:.1} without");
    assert!(
        (with_sun - without).abs() < 0.1 * without,
        "{with_sun} vs {without}"
    );
    // The GPU makes the object's bytes itself.
    let err = run(
        "gpu",
        glossy_demo()
            .add_toml("object", "{ harmonics = \"object.harm.exr\" }")
            .add_toml("run.backend", "\"gpu\""),
    )
    .failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(
        stderr.contains("does not combine with [run] backend"),
        "{stderr}"
    );
    // A missing file is named.
    let err = run(
        "missing",
        glossy_demo().add_toml("object", "{ harmonics = \"nowhere.harm.exr\" }"),
    )
    .failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(stderr.contains("nowhere.harm.exr"), "{stderr}");
    // A proxy cannot be glossy: it is the real scene.
    let text = common::Fixture::parse(relight::demo::SHADOWS_PIPELINE)
        .add_toml("scene.proxy.0.specular", LOBE)
        .text();
    let e = Pipeline::from_str(&text, Path::new("shadows.toml")).unwrap_err();
    assert!(e.to_string().contains("only [[scene.object]] parts"), "{e}");
}
