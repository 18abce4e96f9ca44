//! The light from shadows (issue 11): recovered from data the model itself makes, never NaN at the
//! extremes, and `relight still` on a synthetic photograph against the truth renderer.

mod common;

use assert_cmd::Command;
use common::stream::KeepAll;
use glam::Vec3;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::config::Pipeline;
use relight::demo::small_shadows_text;
use relight::eval::accuracy::relative_l1;
use relight::inverse::{Observation, ShadowLight, ShadowSettings, observe};
use std::path::Path;

fn setup(dir: &Path) -> (Pipeline, relight::bundle::Bundle, Observation) {
    let p = Pipeline::from_str(&small_shadows_text(), Path::new("tests/shadows.toml")).unwrap();
    let b = common::baked(&p, dir, "s.bundle");
    let obs = observe(
        &p.camera,
        &p.scene,
        b.dome(),
        p.file.bake.strata,
        p.file.bake.seed,
        3000,
    );
    (p, b, obs)
}

/// A sky with a sun: smooth light rising toward the zenith plus one cell 400× brighter.
fn sky(b: &relight::bundle::Bundle) -> Vec<Vec3> {
    let sun = b
        .dome()
        .cell_of(Vec3::new(0.5, 0.3, 0.8).normalize())
        .unwrap() as usize;
    b.dome()
        .cells()
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let base = Vec3::new(0.2, 0.25, 0.35) * (0.5 + c.centre.z);
            if i == sun {
                base + Vec3::splat(100.0)
            } else {
                base
            }
        })
        .collect()
}

/// The camera frame the model predicts for light `r`: `ρ_j Σ_i T_ji r_i` at the observed pixels,
/// NaN (unusable) elsewhere, scaled so that the brightest observed value is 0.9.
fn frame_of(obs: &Observation, r: &[Vec3]) -> (Vec<[f32; 3]>, f32) {
    let mut v: Vec<Vec3> = Vec::new();
    for j in 0..obs.pixels.len() {
        let mut s = Vec3::ZERO;
        for (i, ri) in r.iter().enumerate() {
            s += *ri * obs.transport[(j, i)] as f32;
        }
        v.push(s * obs.albedo[j]);
    }
    let max = v.iter().map(|x| x.max_element()).fold(0.0f32, f32::max);
    let scale = 0.9 / max;
    let mut frame = vec![[f32::NAN; 3]; (obs.width * obs.height) as usize];
    for (j, &p) in obs.pixels.iter().enumerate() {
        frame[p as usize] = (v[j] * scale).to_array();
    }
    (frame, scale)
}

#[test]
fn light_drawn_from_the_model_is_recovered() {
    let dir = tempfile::tempdir().unwrap();
    let (_, b, obs) = setup(dir.path());
    assert!(
        obs.shadowed_count() > 500,
        "{} shadowed pixels",
        obs.shadowed_count()
    );
    let truth = sky(&b);
    let (frame, scale) = frame_of(&obs, &truth);
    let mut light = ShadowLight::new(obs, b.dome(), ShadowSettings::default());
    let est = light.estimate(&frame);
    assert!(est.observable && est.converged);
    // Data the model makes exactly: the fit is exact but for f32 rounding of the frame (measured
    // 2e-4); 10x that.
    assert!(est.residual < 2e-3, "residual {}", est.residual);
    // What matters downstream: the blend of the recovered light against the true light's, over
    // the object and the ground it shadows (relative L1 of luminance).
    let all: Vec<u32> = (0..truth.len() as u32).collect();
    let (mut want, mut got) = (BlendSums::default(), BlendSums::default());
    let truth_scaled: Vec<Vec3> = truth.iter().map(|v| *v * scale).collect();
    blend_into(&b, &truth_scaled, &all, &mut want);
    blend_into(&b, &est.radiance, &all, &mut got);
    let e = relative_l1(&want, &got);
    eprintln!(
        "model light: residual {:.2e}, blend error {e:.2e}, {} solves, lambda {:.2e}",
        est.residual, est.solves, est.lambda
    );
    // Measured 5.8e-6 (GCV picks a tiny lambda on exact data); 5e-5 is about 9x, for other CPUs'
    // rounding. A solver that lost the sun or the sky would be off by tens of percent.
    assert!(e < 5e-5, "blend error {e}");
    // A light with twice the sun is a different frame: the warm start from the first light ends
    // where a cold solve does (NNLS has one minimum).
    let brighter: Vec<Vec3> = truth
        .iter()
        .map(|v| if v.x > 50.0 { *v * 2.0 } else { *v })
        .collect();
    let (frame2, _) = frame_of(light.observation(), &brighter);
    let est2 = light.estimate(&frame2);
    assert!(est2.observable && est2.converged);
    let mut cold = ShadowLight::new(
        light.observation().clone(),
        b.dome(),
        ShadowSettings::default(),
    );
    let est3 = cold.estimate(&frame2);
    for (a, c) in est2.radiance.iter().zip(&est3.radiance) {
        assert!(
            (*a - *c).abs().max_element() <= 1e-4 * (1.0 + c.max_element()),
            "{a} vs {c}"
        );
    }
}

#[test]
fn extremes_fall_back_to_the_last_good_light_and_are_never_nan() {
    let dir = tempfile::tempdir().unwrap();
    let (_, b, obs) = setup(dir.path());
    let (good, _) = frame_of(&obs, &sky(&b));
    let n = (obs.width * obs.height) as usize;
    let shadowed: Vec<u32> = (0..obs.pixels.len())
        .filter(|&j| obs.shadowed[j])
        .map(|j| obs.pixels[j])
        .collect();
    let mut light = ShadowLight::new(obs, b.dome(), ShadowSettings::default());
    // Before any good frame: a black frame has no light to solve for; zero light, not NaN.
    let black = light.estimate(&vec![[0.0; 3]; n]);
    assert!(!black.observable);
    assert!(black.radiance.iter().all(|v| *v == Vec3::ZERO));
    let first = light.estimate(&good);
    assert!(first.observable);
    let mut no_shadow = good.clone();
    for &p in &shadowed {
        no_shadow[p as usize] = [0.5, f32::INFINITY, 0.5];
    }
    let saturated = vec![[1.0; 3]; n];
    let broken = vec![[f32::NAN; 3]; n];
    let negative = vec![[-1.0; 3]; n];
    for (name, frame) in [
        ("no shadow in view", no_shadow),
        ("saturated", saturated),
        ("broken", broken),
        ("negative", negative),
        ("black", vec![[0.0; 3]; n]),
    ] {
        let e = light.estimate(&frame);
        assert!(!e.observable, "{name}: said observable");
        assert_eq!(
            e.radiance, first.radiance,
            "{name}: not the last good light"
        );
        assert!(e.radiance.iter().all(|v| v.is_finite()), "{name}: NaN");
    }
    // The sunlit floor clipped: only the darkest observed pixels (under 5 %) are left, which is
    // still enough to solve from — it must not fail, and must give finite light.
    let mut clipped = good.clone();
    let mut greens: Vec<f32> = shadowed.iter().map(|&p| good[p as usize][1]).collect();
    greens.sort_by(f32::total_cmp);
    let cut = greens[greens.len() / 25];
    for v in clipped.iter_mut() {
        if v[1] > cut {
            *v = [1.0; 3];
        }
    }
    let e = light.estimate(&clipped);
    assert!(e.radiance.iter().all(|v| v.is_finite()), "clipped: NaN");
    eprintln!(
        "clipped floor: observable {}, {:?} usable",
        e.observable, e.usable
    );
    assert!(
        e.observable,
        "162 of 3000 usable is above the 1-in-50 floor"
    );
}

#[test]
fn still_photograph_against_the_truth_renderer() {
    use relight::env::open_environment;
    use relight::eval::truth::{Quadrature, render_with};
    use relight::eval::world::{percentile_green, region_error};
    let dir = tempfile::tempdir().unwrap();
    let text = small_shadows_text();
    let pipeline = common::write(dir.path(), "shadows.toml", &text);
    let p = Pipeline::load(&pipeline).unwrap();
    let env = open_environment("room").unwrap();
    let q = Quadrature::new(env.as_ref(), p.dome.spec().domain, 4096).unwrap();
    let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
    // Exposed for the brightest channel (the room's lamps are warm: green's exposure clips red).
    let brightest: Vec<[f32; 3]> = truth
        .without_object
        .iter()
        .map(|v| [0.0, v[0].max(v[1]).max(v[2]), 0.0])
        .collect();
    let white = 1.1 * percentile_green(&brightest, 0.99);
    let flat: Vec<f32> = truth.without_object.iter().flatten().copied().collect();
    let photo = relight::eval::synth::expose_to_srgb8(
        &flat,
        &relight::eval::synth::Sensor {
            white,
            noise: 0.005,
            seed: 1,
        },
    );
    let (w, h) = p.camera.size();
    let photo_path = dir.path().join("photo.png");
    relight::image_io::write_png_bytes(&photo_path, w, h, &photo).unwrap();
    let out = dir.path().join("out.png");
    Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["still", "shadows.toml", "photo.png", "-o", "out.png"])
        .assert()
        .success();
    let composite = image::open(&out).unwrap().to_rgb8().into_raw();
    let bundle = relight::bundle::Bundle::open(&dir.path().join(p.cache_path())).unwrap();
    let e_still = region_error(&bundle, &composite, &truth.with_object, white);
    // The photo itself (no object) against the truth with it: what compositing must improve on.
    let e_photo = region_error(&bundle, &photo, &truth.with_object, white);
    eprintln!(
        "still: region error {:.2} % (the photo without the object: {:.2} %)",
        100.0 * e_still,
        100.0 * e_photo
    );
    // Measured 2.4 % against 17 % for the bare photo; twice the measured value.
    assert!(e_still < 0.05, "still error {e_still}");
    assert!(e_still < 0.25 * e_photo);
    // With the photo's own shadow colour (a physical photo: its transfer is near grey, so the
    // result stays as good).
    Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args([
            "still",
            "shadows.toml",
            "photo.png",
            "-o",
            "measured.png",
            "--shadow-colour",
            "measured",
        ])
        .assert()
        .success();
    let measured = image::open(dir.path().join("measured.png"))
        .unwrap()
        .to_rgb8()
        .into_raw();
    let e_measured = region_error(&bundle, &measured, &truth.with_object, white);
    eprintln!(
        "still with the measured shadow colour: {:.2} %",
        100.0 * e_measured
    );
    assert!(e_measured < 0.05, "measured colour error {e_measured}");
    // The same photo lit from a probe image taken with it instead (linear EXR, in the truth's
    // units: the factor to the photo's is 1/white).
    let calib = relight::calib::parse_probe(
        relight::calib::DEMO_PROBE,
        Path::new("calib/demo-probe.toml"),
    )
    .unwrap();
    let probe = relight::eval::synth::render_probe(env.as_ref(), &calib, 2);
    let px: Vec<[f32; 3]> = probe.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    relight::image_io::write_exr_layers(
        &dir.path().join("probe.exr"),
        calib.lens.width,
        calib.lens.height,
        &[("probe", &px)],
    )
    .unwrap();
    // Each probe run's standard error: it says the photo's gain against the probe's light (the
    // probe path's check, issue 32).
    let probe_run = |scale: f32, out: &str| {
        let o = Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir.path())
            .args(["still", "shadows.toml", "photo.png", "-o", out])
            .args(["--probe", "probe.exr", "--probe-scale", &format!("{scale}")])
            .output()
            .unwrap();
        assert!(o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let right = probe_run(1.0 / white, "probe.png");
    let scale = format!("{}", 1.0 / white);
    let lit = image::open(dir.path().join("probe.png"))
        .unwrap()
        .to_rgb8()
        .into_raw();
    let e_probe = region_error(&bundle, &lit, &truth.with_object, white);
    eprintln!("still with the probe: {:.2} %", 100.0 * e_probe);
    // Measured 2.6 % (the light from shadows above: 2.4 %); 5 % is about twice that.
    assert!(e_probe < 0.05, "probe still error {e_probe}");
    // The probe path's check (issue 32): at the right `--probe-scale` the gain holds (no
    // warning); at twice it (the exposure ratio wrong) it reads ½.
    assert!(
        right.contains("camera gain against the probe's light") && !right.contains("warning"),
        "{right}"
    );
    let wrong = probe_run(2.0 / white, "p.png");
    eprintln!(
        "{}",
        wrong
            .lines()
            .filter(|l| l.contains("gain") || l.contains("warning"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert!(
        wrong.contains("warning") && wrong.contains("--probe-scale"),
        "{wrong}"
    );
    // `[run] sun` in the pipeline: `relight still` takes it as `relight run` does (one code
    // path, `assemble::light_still`), from the photo's shadows and from the probe image alike.
    let with_sun = relight::config::TomlEdit::parse(&text)
        .unwrap()
        .add("run.sun", relight::edit::value("{}"))
        .unwrap()
        .text();
    common::write(dir.path(), "shadows-sun.toml", &with_sun);
    let o = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["still", "shadows-sun.toml", "photo.png", "-o", "sun.png"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // The room's two lamps, found in the photo's shadows.
    assert!(err.contains("2 sun(s) from the shadows"), "{err}");
    let sun = image::open(dir.path().join("sun.png"))
        .unwrap()
        .to_rgb8()
        .into_raw();
    let e_sun = region_error(&bundle, &sun, &truth.with_object, white);
    eprintln!(
        "still with [run] sun: {:.2} % (without: {:.2} %)",
        100.0 * e_sun,
        100.0 * e_still
    );
    // Measured 0.77 % against 2.42 % without the lamps as disks (0.32×); half is 1.5× that ratio,
    // and a still that ignored `[run] sun` would be at 1×.
    assert!(e_sun < 0.5 * e_still, "still error with the sun {e_sun}");
    let o = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args([
            "still",
            "shadows-sun.toml",
            "photo.png",
            "-o",
            "probe-sun.png",
            "--probe",
            "probe.exr",
            "--probe-scale",
            &scale,
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("2 as disks of their own"), "{err}");
    let lit = image::open(dir.path().join("probe-sun.png"))
        .unwrap()
        .to_rgb8()
        .into_raw();
    let e_probe_sun = region_error(&bundle, &lit, &truth.with_object, white);
    eprintln!(
        "still with the probe and [run] sun: {:.2} % (without: {:.2} %)",
        100.0 * e_probe_sun,
        100.0 * e_probe
    );
    // Measured 0.70 % against 2.60 % (0.27×); half, as above.
    assert!(e_probe_sun < 0.5 * e_probe, "{e_probe_sun}");
    // A photo of the wrong size names both sizes.
    image::save_buffer(
        dir.path().join("small.png"),
        &[0u8; 3 * 4],
        2,
        2,
        image::ExtendedColorType::Rgb8,
    )
    .unwrap();
    let o = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["still", "shadows.toml", "small.png", "-o", "x.png"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("2x2") && err.contains("160x120"),
        "{err}"
    );
}

/// `[run] light = shadows` through the pipeline: a lossless replay solves every camera frame from
/// its own shadows and its output equals, byte for byte, the plain functions on the same frames
/// (estimate → choose → blend → composite, the solver's warm start carried along in order); a live
/// run holds the camera rate and reports the solves.
#[test]
fn the_pipeline_lights_each_frame_from_its_own_shadows() {
    use relight::calib::{DEMO_PROBE, parse_probe};
    use relight::composite::Compositor;
    use relight::eval::synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe};
    use relight::pipeline::{
        CameraSource, Limits, Method, Pace, Policy, ProbeImage, ProbeSource, Recorder,
        ReplayCamera, ReplayProbe, StreamReader, VideoFrame, run,
    };
    use relight::prune::cell_energy;
    use std::sync::Arc;
    let dir = tempfile::tempdir().unwrap();
    let (p, b, obs) = setup(dir.path());
    let light = ShadowLight::new(obs, b.dome(), ShadowSettings::default());
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    let day = Arc::new(
        SyntheticDay::new(&p.camera, &p.scene, p.dome.spec().domain, &calib, 4, 2.0).unwrap(),
    );
    // Record 6 camera frames (and the probe frames a recording needs; the run ignores them).
    let rec = dir.path().join("rec");
    let mut cam = SyntheticCamera::new(day.clone(), 300.0).unwrap();
    let mut probe = SyntheticProbe::new(day.clone(), 100.0).unwrap();
    let mut r = Recorder::create(&rec, cam.size(), probe.size()).unwrap();
    let (w, h) = cam.size();
    let mut f = VideoFrame::new(w, h);
    let mut img = ProbeImage::new(probe.size().0, probe.size().1);
    for k in 0..6 {
        assert!(cam.next(&mut f).unwrap());
        r.camera(&f).unwrap();
        if k % 3 == 0 {
            assert!(probe.next(&mut img).unwrap());
            r.probe(&img).unwrap();
        }
    }
    drop(r);
    let sampler = relight::probe::ProbeSampler::new(&calib, b.dome());
    let energy = cell_energy(&b);
    let plan = relight::composite::CompositePlan::new(&b);
    let m = Method {
        light: relight::pipeline::LightInput::Shadows(&light),
        ..Method::plain(&b, &sampler, &energy, &plan)
    };
    let got = KeepAll::default();
    let report = run(
        &m,
        Box::new(ReplayCamera::open(&rec, Pace::Fast, false).unwrap()),
        Box::new(ReplayProbe::open(&rec, Pace::Fast, false).unwrap()),
        Box::new(got.clone()),
        Policy::Lossless,
        Limits::default(),
        2,
    )
    .unwrap();
    let got = got.frames();
    assert_eq!(report.frames_out, 6);
    assert_eq!(report.lighting_updates, 6, "one solve per camera frame");
    let s = report.shadows.expect("the report carries the solves");
    assert_eq!(s.solves, 6);
    // The plain functions on the same frames.
    let mut plain = light.clone();
    let mut reader = StreamReader::open(&rec.join("camera.rlr")).unwrap();
    let mut buf = Vec::new();
    let table = relight::color::srgb8_to_linear_table();
    let mut k = 0;
    while reader.next(&mut buf).unwrap().is_some() {
        let linear: Vec<[f32; 3]> = buf
            .chunks_exact(3)
            .map(|c| {
                [
                    table[c[0] as usize],
                    table[c[1] as usize],
                    table[c[2] as usize],
                ]
            })
            .collect();
        let est = plain.estimate(&linear);
        let c = m.model.choose(&b, &energy, &est.radiance);
        let mut sums = BlendSums::default();
        blend_into(&b, &c.weights, &c.report.kept, &mut sums);
        let (mut want, mut map) = (Vec::new(), relight::composite::GainMap::default());
        let plan = relight::composite::CompositePlan::new(&b);
        Compositor::default()
            .gain_map(&plan, &b, &sums, &mut map)
            .unwrap();
        Compositor::default()
            .apply(&plan, &map, &buf, w, h, &mut want)
            .unwrap();
        assert!(got[k] == want, "frame {k} differs from the plain functions");
        k += 1;
    }
    assert_eq!(k, 6);
    // Live, on the synthetic camera: the camera rate holds and the solves are reported.
    let report = run(
        &m,
        Box::new(SyntheticCamera::new(day.clone(), 30.0).unwrap()),
        Box::new(SyntheticProbe::new(day, 10.0).unwrap()),
        Box::new(KeepAll::default()),
        Policy::Live,
        Limits {
            duration: Some(std::time::Duration::from_secs(3)),
            ..Default::default()
        },
        2,
    )
    .unwrap();
    let s = report.shadows.clone().expect("solves reported");
    eprintln!(
        "live: {} frames in, {} out, {} solves ({} unobservable), solve p50 {:.1} ms, lighting age p50 {:.0} ms",
        report.frames_in,
        report.frames_out,
        s.solves,
        s.unobservable,
        s.solve_ms_p50,
        report.lighting_age_ms.p50
    );
    assert!(s.solves > 0 && report.lighting_updates == s.solves);
    // No machine-speed assertion (2 shared cores run the synthetic camera, the solve and the
    // composite here): frames flow and the report accounts for each one.
    assert!(report.frames_out > 0);
    let d = &report.dropped;
    assert_eq!(
        report.frames_in,
        report.frames_out + d.camera_source + d.compositor + d.sink,
        "{report:?}"
    );
}

/// A textured floor (the demo's checker) with a real post, its albedo unknown: fitted from a clip
/// of 7 frames under a sun moving 90° in azimuth, against the scene's true albedo where the pixel
/// was seen lit.
#[test]
fn albedo_of_a_textured_floor_from_a_clip() {
    use relight::env::open_environment;
    use relight::eval::synth::{Sensor, expose_to_srgb8};
    use relight::eval::truth::{Quadrature, render_without_object};
    use relight::eval::world::percentile_green;
    use relight::inverse::albedo::fit_albedo;
    let text = common::checker_with_post().text();
    let p = Pipeline::from_str(&text, Path::new("tests/checker-post.toml")).unwrap();
    let obs = observe(
        &p.camera,
        &p.scene,
        &p.dome,
        p.file.bake.strata,
        p.file.bake.seed,
        3000,
    );
    let truth = obs.albedo.clone();
    let mut white = None;
    let frames: Vec<Vec<[f32; 3]>> = (0..7)
        .map(|k| {
            let env = open_environment(&format!("sunny:45:{}", 20 + 15 * k)).unwrap();
            let q = Quadrature::new(env.as_ref(), p.dome.spec().domain, 2048).unwrap();
            let img = render_without_object(&p.camera, &p.scene, &q);
            let w = *white.get_or_insert_with(|| {
                let b: Vec<[f32; 3]> = img
                    .iter()
                    .map(|v| [0.0, v[0].max(v[1]).max(v[2]), 0.0])
                    .collect();
                1.1 * percentile_green(&b, 0.99)
            });
            let flat: Vec<f32> = img.iter().flatten().copied().collect();
            let bytes = expose_to_srgb8(
                &flat,
                &Sensor {
                    white: w,
                    noise: 0.005,
                    seed: k,
                },
            );
            bytes
                .chunks_exact(3)
                .map(|c| [0, 1, 2].map(|i| relight::color::srgb_to_linear(f32::from(c[i]) / 255.0)))
                .collect()
        })
        .collect();
    let m = truth.len();
    let mean = obs.scale_albedo();
    let mut light = ShadowLight::new(obs, &p.dome, ShadowSettings::default());
    let fit = fit_albedo(&mut light, &frames, mean, 8);
    assert_eq!(fit.frames_used, 7);
    // Seen lit: exposure (Σ_t P²) above half the median's: not in the post's umbra all the time.
    let mut ex = fit.exposure.clone();
    ex.sort_by(f64::total_cmp);
    let lit_floor = 0.5 * ex[m / 2];
    let mut errs: Vec<f32> = (0..m)
        .filter(|&j| fit.exposure[j] >= lit_floor)
        .map(|j| ((fit.albedo[j] - truth[j]).abs() / truth[j]).max_element())
        .collect();
    errs.sort_by(f32::total_cmp);
    let (median, p90) = (errs[errs.len() / 2], errs[9 * errs.len() / 10]);
    // The starting point (uniform mean) is off by the checker's contrast.
    let start = (0..m)
        .map(|j| ((mean - truth[j]).abs() / truth[j]).max_element())
        .fold(0.0f32, f32::max);
    eprintln!(
        "albedo from a clip: {} of {m} pixels seen lit, relative error median {:.2} %, p90 {:.2} % (uniform start: up to {:.0} %), last change {:.2e}",
        errs.len(),
        100.0 * median,
        100.0 * p90,
        100.0 * start,
        fit.last_change
    );
    // The issue's goal is 2 %: measured 0.56 % median and 2.34 % at the 90th percentile (8
    // accelerated rounds; 0.57 % and 2.30 % plain) with
    // the scale fixed by the ground's pixels (1.4 % and 3.3–3.5 % when it was fixed over every
    // pixel, the post's faces included, whose albedo the clip does not determine). Bounds: the
    // median within 1 % (1.75x, below the whole-pixel scale's 1.4 %), the p90 1.5x.
    assert!(median < 0.01, "median albedo error {median}");
    assert!(p90 < 0.035, "p90 albedo error {p90}");
    // The uniform start is off by the checker's contrast at every pixel (each square's albedo is
    // 15–20 % from the mean): a fit that did nothing could not pass the median bound above.
    assert!(start > 0.3, "{start}");
}

/// The colour of shadows (paper §3.4): a photo whose shadows were shifted by a known per-channel
/// transfer `o_c = o^γ_c` gives that transfer back, and the compositor applies a transfer to the
/// inserted shadows as `q^γ_c` of their luminance ratio.
#[test]
fn shadow_colour_measured_from_a_shifted_photo() {
    use relight::color::luminance;
    use relight::composite::Compositor;
    use relight::env::open_environment;
    use relight::eval::synth::{Sensor, expose_to_srgb8};
    use relight::eval::truth::{Quadrature, render_without_object};
    use relight::inverse::colour::measure;
    let dir = tempfile::tempdir().unwrap();
    let (p, b, obs) = setup(dir.path());
    let env = open_environment("sunny:40:60").unwrap();
    let q = Quadrature::new(env.as_ref(), p.dome.spec().domain, 4096).unwrap();
    let img = render_without_object(&p.camera, &p.scene, &q);
    // The lit floor's value: the median of the observed ground pixels no cell reaches occluded.
    let lit: Vec<Vec3> = (0..obs.pixels.len())
        .filter(|&j| obs.on_ground[j] && !obs.shadowed[j])
        .map(|j| Vec3::from(img[obs.pixels[j] as usize]))
        .collect();
    let mut g: Vec<f32> = lit.iter().map(|v| v.y).collect();
    g.sort_by(f32::total_cmp);
    let u = lit.iter().copied().find(|v| v.y == g[g.len() / 2]).unwrap();
    // Warm shadows (a painter's brown shift): the sky alone makes them blue, γ ≈ (1.22, 0.99, 0.69).
    let gamma_true = [0.8f32, 1.0, 1.3];
    let shifted: Vec<f32> = img
        .iter()
        .flat_map(|v| {
            let o = (luminance(Vec3::from(*v)) / luminance(u)).min(1.0);
            if o >= 1.0 {
                *v
            } else {
                [0, 1, 2].map(|c| u[c] * o.powf(gamma_true[c]))
            }
        })
        .collect();
    let white = 1.6 * luminance(u);
    let photo = |linear: &[f32]| -> Vec<[f32; 3]> {
        expose_to_srgb8(
            linear,
            &Sensor {
                white,
                noise: 0.005,
                seed: 3,
            },
        )
        .chunks_exact(3)
        .map(|c| [0, 1, 2].map(|i| relight::color::srgb_to_linear(f32::from(c[i]) / 255.0)))
        .collect()
    };
    let m = measure(&obs, &photo(&shifted)).expect("enough lit and shadowed ground");
    let natural = measure(
        &obs,
        &photo(&img.iter().flatten().copied().collect::<Vec<_>>()),
    )
    .unwrap();
    eprintln!(
        "shadow colour: measured {:?} on {} pixels (rms log error {:.3}), true {gamma_true:?}; the unshifted photo's {:?}",
        m.gamma, m.pixels, m.rms_log_error, natural.gamma
    );
    for (got, want) in m.gamma.iter().zip(gamma_true) {
        // 8-bit steps and 0.5 % noise on ln o over 55 pixels: measured within 0.041 of the truth;
        // 0.08 is twice that.
        assert!((got - want).abs() < 0.08, "{:?}", m.gamma);
    }
    // The unshifted photo's own transfer (the blue sky's) is far from the shifted one in red and
    // blue: the measurement sees the shift, not the light.
    assert!(
        (natural.gamma[0] - m.gamma[0]).abs() > 0.1 && (natural.gamma[2] - m.gamma[2]).abs() > 0.1
    );

    // The compositor applies a transfer: each inserted shadow pixel's channels are darkened by
    // q^γ_c, q its luminance ratio, computed here independently from the blend.
    let all: Vec<u32> = (0..b.dome().len() as u32).collect();
    let r = sky(&b);
    let mut sums = BlendSums::default();
    blend_into(&b, &r, &all, &mut sums);
    let (w, h) = p.camera.size();
    let grey = vec![200u8; (3 * w * h) as usize];
    let mut out = Vec::new();
    Compositor::with_shadow_colour(gamma_true)
        .composite(&b, &sums, &grey, w, h, &mut out)
        .unwrap();
    let decode = relight::color::srgb8_to_linear_table();
    let c200 = decode[200];
    let (mut checked, mut worst) = (0, 0.0f32);
    for (k, &px) in b.region().influence.pixels.iter().enumerate() {
        let (d, s) = (Vec3::from(sums.shadow[k]), Vec3::from(sums.unshadowed[k]));
        let q = 1.0 - luminance(d) / luminance(s);
        if !(0.2..0.9).contains(&q) {
            continue;
        }
        for c in 0..3 {
            let want = c200 * q.powf(gamma_true[c]);
            let got = decode[out[3 * px as usize + c] as usize];
            worst = worst.max((got - want).abs() / want);
        }
        checked += 1;
    }
    eprintln!("compositor transfer: {checked} shadow pixels, worst relative error {worst:.4}");
    // One 8-bit step near 0.3 of full scale is about 1.5 % of the value; 2 % bounds it.
    assert!(
        checked > 20 && worst < 0.02,
        "{checked} pixels, worst {worst}"
    );
}

/// `relight albedo` as a user runs it (issue 11, §3.2 b): the scene model says the floor is one
/// grey, the real floor is the checker. A clip of the real floor under a moving sun gives the
/// albedo map back; `[run] light = { kind = "shadows", albedo = … }` reads it, and the photo's
/// light solved with it fits the photo better than with the model's grey; `relight still
/// --albedo` composites with it. A damaged map is refused with a message naming it.
#[test]
fn albedo_command_fits_a_clip_that_the_solve_then_uses() {
    use relight::env::open_environment;
    use relight::eval::synth::{Sensor, expose_to_srgb8};
    use relight::eval::truth::{Quadrature, render_with};
    use relight::eval::world::{percentile_green, region_error};
    let dir = tempfile::tempdir().unwrap();
    let real = common::checker_with_post();
    let real_p = Pipeline::from_str(&real.text(), Path::new("real.toml")).unwrap();
    // The user's model: the checker's mean grey (a = [0.42, 0.38, 0.33], b = [0.30, 0.27, 0.24]).
    let model = common::Fixture::parse(&real.text())
        .set_toml("scene.ground.material", "{ albedo = [0.36, 0.325, 0.285] }");
    common::write(dir.path(), "model.toml", &model.text());
    let (w, h) = real_p.camera.size();
    // 7 frames of a sun moving 90° in azimuth, and a photo under a sun not in the clip.
    let mut white = None;
    let mut shoot = |sky: &str, seed: u64, name: &str| {
        let env = open_environment(sky).unwrap();
        let q = Quadrature::new(env.as_ref(), real_p.dome.spec().domain, 2048).unwrap();
        let img = render_with(&real_p.camera, &real_p.scene, &q, &|_| {});
        let wt = *white.get_or_insert_with(|| {
            let b: Vec<[f32; 3]> = img
                .without_object
                .iter()
                .map(|v| [0.0, v[0].max(v[1]).max(v[2]), 0.0])
                .collect();
            1.1 * percentile_green(&b, 0.99)
        });
        let flat: Vec<f32> = img.without_object.iter().flatten().copied().collect();
        let bytes = expose_to_srgb8(
            &flat,
            &Sensor {
                white: wt,
                noise: 0.005,
                seed,
            },
        );
        relight::image_io::write_png_bytes(&dir.path().join(name), w, h, &bytes).unwrap();
        (bytes, img.with_object, wt)
    };
    std::fs::create_dir(dir.path().join("clip")).unwrap();
    for k in 0..7u64 {
        shoot(
            &format!("sunny:45:{}", 20 + 15 * k),
            k,
            &format!("clip/{k:02}.png"),
        );
    }
    let (photo, truth_with, wt) = shoot("sunny:50:70", 99, "photo.png");
    Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["albedo", "model.toml", "clip", "-o", "albedo.exr"])
        .assert()
        .success();
    let (mw, mh, map) = relight::image_io::read_exr_rgb(&dir.path().join("albedo.exr")).unwrap();
    assert_eq!((mw as u32, mh as u32), (w, h));

    // The map where the light is solved, against the real floor's albedo.
    let with_map = model.clone().add_toml(
        "run.light",
        r#"{ kind = "shadows", albedo = "albedo.exr" }"#,
    );
    let map_file = common::write(dir.path(), "with-map.toml", &with_map.text());
    let p = Pipeline::load(&map_file).unwrap();
    let bundle = relight::bundle::Bundle::open(&dir.path().join(p.cache_path())).unwrap();
    let mut fitted =
        relight::assemble::shadow_light(&p, &bundle, ShadowSettings::default()).unwrap();
    let model_p = Pipeline::load(&dir.path().join("model.toml")).unwrap();
    let mut grey =
        relight::assemble::shadow_light(&model_p, &bundle, ShadowSettings::default()).unwrap();
    let real_obs = observe(
        &real_p.camera,
        &real_p.scene,
        bundle.dome(),
        real_p.file.bake.strata,
        real_p.file.bake.seed,
        3000,
    );
    assert_eq!(real_obs.pixels, fitted.observation().pixels);
    let mut errs: Vec<f32> = fitted
        .observation()
        .pixels
        .iter()
        .zip(&real_obs.albedo)
        .zip(&fitted.observation().albedo)
        .map(|((&px, t), a)| {
            assert_eq!(
                a.to_array(),
                map[px as usize],
                "the solve holds the map's albedo"
            );
            ((*a - *t).abs() / *t).max_element()
        })
        .collect();
    errs.sort_by(f32::total_cmp);
    let median = errs[errs.len() / 2];
    // The photo's light with the map and with the model's grey: the residual of the fit.
    let linear = relight::color::decode_srgb8(&photo);
    let (e_map, e_grey) = (fitted.estimate(&linear), grey.estimate(&linear));
    eprintln!(
        "albedo command: median albedo error {:.2} % over all {} solved pixels; photo residual \
         {:.2} % with the map, {:.2} % with the model's grey",
        100.0 * median,
        errs.len(),
        100.0 * e_map.residual,
        100.0 * e_grey.residual
    );
    // Over all solved pixels (also those in the post's umbra in every frame, which the clip
    // cannot separate): measured 0.69 % against 15–20 % for the grey at the command's default 24
    // accelerated rounds (0.69 % at 8 plain ones; 1.21 % with the scale fixed over every pixel,
    // the post's faces included); bound 1.21 %, the old scale's, which a fit
    // handing the post's drift to the floor would not pass.
    assert!(median < 0.0121, "median albedo error {median}");
    // The checker the grey model cannot explain is most of its residual: measured 2.86 % and
    // 16.6 % (0.17x); the map must at least halve it.
    assert!(e_map.residual < 0.5 * e_grey.residual);

    // With `[run] sun` in the pipeline each frame's sun is found in its shadows and solved as a
    // disk: the same clip, the same pixels. Measured: median 0.56 %, 90th percentile 1.97 %
    // (without: 0.69 %, 2.81 %; the tail is the pixels beside the post's shadow edges; at 8 plain
    // rounds 0.64 / 2.37 % and 0.69 / 3.23 %). Bounds: the median as without, the 90th percentile
    // below 0.9× the one without (0.71× measured; a fit that kept no disk gives 1×).
    common::write(
        dir.path(),
        "model-sun.toml",
        &model.clone().add_toml("run.sun", "{}").text(),
    );
    Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["albedo", "model-sun.toml", "clip", "-o", "albedo-sun.exr"])
        .assert()
        .success();
    let (_, _, sun_map) =
        relight::image_io::read_exr_rgb(&dir.path().join("albedo-sun.exr")).unwrap();
    let mut sun_errs: Vec<f32> = real_obs
        .pixels
        .iter()
        .zip(&real_obs.albedo)
        .map(|(&px, t)| ((Vec3::from_array(sun_map[px as usize]) - *t).abs() / *t).max_element())
        .collect();
    sun_errs.sort_by(f32::total_cmp);
    let sun_median = sun_errs[sun_errs.len() / 2];
    let p90 = |e: &[f32]| e[e.len() * 9 / 10];
    eprintln!(
        "albedo command with [run] sun: median {:.2} %, 90th percentile {:.2} % (without: {:.2} %, \
         {:.2} %)",
        100.0 * sun_median,
        100.0 * p90(&sun_errs),
        100.0 * median,
        100.0 * p90(&errs)
    );
    assert!(
        sun_median < 0.0121,
        "median albedo error with the sun {sun_median}"
    );
    assert!(
        p90(&sun_errs) < 0.9 * p90(&errs),
        "with the sun {} against {}",
        p90(&sun_errs),
        p90(&errs)
    );

    // The grey model does not fit a photo of the checker floor (the scene-fit check, issue 32:
    // 91 % of the pixels off by more than 15 %, measured): `relight still` refuses it.
    let refused = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["still", "model.toml", "photo.png", "-o", "grey.png"])
        .output()
        .unwrap();
    assert!(
        !refused.status.success()
            && String::from_utf8_lossy(&refused.stderr).contains("does not match"),
        "the grey model was not refused"
    );
    // relight still --albedo: the composite against the truth, with the map (which fits) and
    // with the grey (composited anyway, to compare).
    for (out, extra) in [("grey.png", "--force"), ("map.png", "--albedo=albedo.exr")] {
        let args = vec!["still", "model.toml", "photo.png", "-o", out, extra];
        Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir.path())
            .args(&args)
            .assert()
            .success();
    }
    let score = |f: &str| {
        let c = image::open(dir.path().join(f))
            .unwrap()
            .to_rgb8()
            .into_raw();
        region_error(&bundle, &c, &truth_with, wt)
    };
    let (s_grey, s_map) = (score("grey.png"), score("map.png"));
    eprintln!(
        "still on the checker floor: region error {:.2} % with the map, {:.2} % with the grey",
        100.0 * s_map,
        100.0 * s_grey
    );
    // Measured 5.93 % against 7.42 % (0.80x; 5.31 %, 0.72x, against the truth's earlier 8 × 8
    // disks: the rest is the 400 cells' own error under the sun, which no albedo removes);
    // bound 0.9x.
    assert!(s_map < 0.9 * s_grey, "{s_map} vs {s_grey}");

    // A damaged map: a zero albedo where the light is solved, and a map of another size.
    let mut bad = map.clone();
    bad[fitted.observation().pixels[0] as usize] = [0.3, 0.0, 0.3];
    relight::image_io::write_exr_layers(&dir.path().join("albedo.exr"), w, h, &[("albedo", &bad)])
        .unwrap();
    let e = relight::assemble::shadow_light(&p, &bundle, ShadowSettings::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("albedo.exr") && e.contains("is 0 in green"),
        "{e}"
    );
    relight::image_io::write_exr_layers(
        &dir.path().join("albedo.exr"),
        2,
        2,
        &[("albedo", &bad[..4])],
    )
    .unwrap();
    let e = relight::assemble::shadow_light(&p, &bundle, ShadowSettings::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("2x2") && e.contains(&format!("{w}x{h}")), "{e}");
}

/// The solve's reported condition number is the 2-norm condition number of its regularized system
/// in standard form, `[T C⁻ᵀ; λI]` with `RᵀR = C Cᵀ`, as an SVD computed here from the matrices
/// themselves finds it (not from the regularizer's eigenvalues): on a random transport and penalty,
/// within 1e-8 relative (the eigen- and singular-value solvers' rounding on a 12-cell system is
/// about 1e-12; the bound leaves room for the spread of magnitudes λ spans).
#[test]
fn the_condition_number_is_the_regularized_systems() {
    use nalgebra::DMatrix;
    use relight::inverse::regularize::Regularizer;
    let (m, n) = (40usize, 12usize);
    let rnd = |k: usize| (relight::rng::hash4(7, k as u64, 0, 0) % 10_000) as f64 / 10_000.0;
    let t = DMatrix::from_fn(m, n, |i, j| rnd(i * n + j));
    let a = DMatrix::from_fn(n, n, |i, j| rnd(10_000 + i * n + j) - 0.5);
    let penalty = &a * a.transpose() + DMatrix::identity(n, n) * 0.1;
    let reg = Regularizer::with_penalty(&(t.transpose() * &t), m, penalty.clone());
    let c = penalty.cholesky().unwrap().l();
    // Ã = T C⁻ᵀ: solve C X = Tᵀ, then Ã = Xᵀ.
    let tilde = c
        .solve_lower_triangular(&t.transpose())
        .unwrap()
        .transpose();
    let s_max_a = tilde.clone().svd(false, false).singular_values.max();
    for lambda in [0.0, 1e-3 * s_max_a, 0.1 * s_max_a, s_max_a] {
        let mut stacked = DMatrix::zeros(m + n, n);
        stacked.view_mut((0, 0), (m, n)).copy_from(&tilde);
        stacked
            .view_mut((m, 0), (n, n))
            .copy_from(&(DMatrix::identity(n, n) * lambda));
        let s = stacked.svd(false, false).singular_values;
        let want = s.max() / s.min();
        let got = reg.condition(lambda);
        assert!(
            (got / want - 1.0).abs() < 1e-8,
            "lambda {lambda}: condition {got} against the SVD's {want}"
        );
    }
}

/// `relight bench shadows --quick`, run as a user would (bundle baked into a fresh directory), and
/// the ratios it measures held: the light from shadows against the probe on the same frames
/// (`plain` case, camera noise σ = 0.5 %, the only noise level run). Measured on this machine (the
/// bench is deterministic: its seeds are fixed): shadow-ratio error 0.83× the probe's under
/// `sunny:40:60` and 0.95× under `room`, held to the first goal of 1.5×; object error 1.67× and
/// 1.04×, held to 1.5 × 1.64 and 1.5 × 1.12 (the figures of the three-noise run these bounds were
/// first set on); the light's total 1.23× and 1.01× the truth's (`light_scale`), held below 1.35
/// (too bright, as docs/shadows.md explains: the dome-only solve's known fault, guarded from
/// getting worse); under `overcast` both errors small (object 0.98 %, shadow ratio 0.20 %), held to
/// 5 % and 2 %. A frame
/// without shadows is unobservable under every sky, and each observable solve reports its
/// condition number (1.0e5–1.3e6 here). Then the suns found in the shadows (`shadows+sun`) against
/// the probe's own (`probe+sun`), and the direction they were found in (see the comments below).
#[test]
fn the_quick_shadows_bench_holds_its_ratios() {
    let rows = common::bench_rows(&[
        "bench",
        "shadows",
        "--quick",
        "--sky",
        "sunny:40:60",
        "--sky",
        "sunny:15:200",
        "--sky",
        "room",
        "--sky",
        "overcast",
        // Last, so that the skies before keep their probes' noise draws (seeded by position).
        "--sky",
        "sunny:40:240",
        "--noise",
        "0.005",
    ]);
    let find = |sky: &str, light: &str, case: &str, noise: Option<f64>| {
        rows.iter()
            .find(|r| {
                r["sky"] == sky
                    && r["light"] == light
                    && r["case"] == case
                    && noise.is_none_or(|n| (r["noise"].as_f64().unwrap() - n).abs() < 1e-9)
            })
            .unwrap_or_else(|| panic!("no row {sky} {light} {case} {noise:?}"))
    };
    let f = common::row_f64;
    for (sky, object_ratio) in [("sunny:40:60", 1.5 * 1.64), ("room", 1.5 * 1.12)] {
        let probe = find(sky, "probe", "plain", None);
        let shadows = find(sky, "shadows", "plain", Some(0.005));
        let (so, ss) = (
            f(shadows, "rel_rmse_object") / f(probe, "rel_rmse_object"),
            f(shadows, "rel_rmse_shadow") / f(probe, "rel_rmse_shadow"),
        );
        eprintln!("{sky}: object {so:.2}x, shadow ratio {ss:.2}x the probe's");
        assert!(ss <= 1.5, "{sky}: shadow-ratio error {ss:.2}x the probe's");
        assert!(
            so <= object_ratio,
            "{sky}: object error {so:.2}x the probe's"
        );
        assert!(f(shadows, "light_scale") < 1.35, "{sky}: {shadows}");
        assert!(f(shadows, "condition") > 1.0, "{sky}: {shadows}");
    }
    let overcast = find("overcast", "shadows", "plain", Some(0.005));
    assert!(f(overcast, "rel_rmse_object") < 0.05, "{overcast}");
    assert!(f(overcast, "rel_rmse_shadow") < 0.02, "{overcast}");
    for sky in ["sunny:40:60", "room", "overcast"] {
        assert_eq!(find(sky, "shadows", "no-shadow", None)["observable"], false);
    }
    // The suns and lamps found in the shadows (issue 29), at σ = 0.5 %. Measured (160×120, the
    // truth's disks on 32 × 32 directions): direction off by 0.27° (sunny:40:60), 0.010° (the
    // sun 15° up), the room's two lamps 0.05°; with half the shadow hidden 0.23° and 0.00°. The
    // goal is 0.5° (with the truth's old 8 × 8 disks the 40° sun's half-hidden case was 0.68°:
    // the search fitted the truth's penumbra staircase).
    let sun_err = |r: &serde_json::Value| r["sun_error_deg"].as_f64().unwrap();
    for (sky, case, suns, bound) in [
        ("sunny:40:60", "plain", 1, 0.5),
        ("sunny:40:60", "half-hidden", 1, 0.5),
        ("sunny:40:240", "plain", 1, 0.5),
        ("sunny:40:240", "half-hidden", 1, 0.5),
        ("sunny:15:200", "plain", 1, 0.5),
        ("sunny:15:200", "half-hidden", 1, 0.5),
        ("room", "plain", 2, 0.5),
    ] {
        let r = find(sky, "shadows+sun", case, Some(0.005));
        assert_eq!(r["suns"], suns, "{sky} {case}: {r}");
        assert!(
            sun_err(r) <= bound,
            "{sky} {case}: sun {:.3}° off",
            sun_err(r)
        );
    }
    // Against the probe with its own sun and lamps: measured object / shadow-ratio error ratios
    // 0.68× / 13.3× (sunny:40:60), 3.45× / 1.94× (sunny:15:200), 1.39× / 1.32× (room). The
    // issue's goal (object within 2×, shadow within 1.5×) holds for the room and the 40° sun's
    // object; the others are held to 1.5× their measure, and every one of them must beat the
    // light from shadows without the sun (12.5 % / 10.8 %, 17.6 % / 7.7 %, 3.8 % / 7.2 %). With
    // the truth's disks on 8 × 8 directions they were 0.79× / 13.6×, 2.64× / 1.48×, 1.35× /
    // 1.63×: the finer truth lowered the probe's own errors (0.25 / 0.23 → 0.20 / 0.16 % at 15°,
    // 0.49 / 0.56 → 0.18 / 0.22 % in the room) more than the light from shadows'.
    //
    // The 40° sun's shadow misses because its elevation is not in the picture: from azimuth 60°
    // the post's shadow runs out of the frame's left edge, and only its tip (a longer or shorter
    // shadow) tells elevation from strength on the floor. The same sun from azimuth 240° lays the
    // shadow across the floor in view, tip and all: found 0.00° off (half hidden too), object /
    // shadow ratio 0.29 / 0.28 %, 0.85× / 1.51× the probe's in this run (with the sky first,
    // another draw of the probe's noise, 1.53× / 1.35×: `probe+sun`'s 0.34 / 0.19 % here were
    // 0.19 / 0.21 % there). Held to the object goal (2×) and to 1.2× the shadow's measure, the
    // 10 % its draw moved it and a margin; the 60° sun's 13× could pass neither.
    for (sky, object, shadow) in [
        ("sunny:40:60", 2.0, 1.5 * 13.3),
        ("sunny:40:240", 2.0, 1.2 * 1.51),
        ("sunny:15:200", 1.5 * 3.45, 1.5 * 1.94),
        ("room", 2.0, 1.5),
    ] {
        let probe = find(sky, "probe+sun", "plain", None);
        let plain = find(sky, "shadows", "plain", Some(0.005));
        let r = find(sky, "shadows+sun", "plain", Some(0.005));
        let (ro, rs) = (
            f(r, "rel_rmse_object") / f(probe, "rel_rmse_object"),
            f(r, "rel_rmse_shadow") / f(probe, "rel_rmse_shadow"),
        );
        eprintln!("{sky}: shadows+sun object {ro:.2}x, shadow {rs:.2}x probe+sun's");
        assert!(
            ro <= object && rs <= shadow,
            "{sky}: {ro:.2}x / {rs:.2}x: {r}"
        );
        assert!(
            f(r, "rel_rmse_object") < f(plain, "rel_rmse_object")
                && f(r, "rel_rmse_shadow") < f(plain, "rel_rmse_shadow"),
            "{sky}: the sun did not help: {r} against {plain}"
        );
        // The light's total within 5 % of the truth's (measured 0.982–0.997).
        assert!((f(r, "light_scale") - 1.0).abs() < 0.05, "{sky}: {r}");
    }
    // Under overcast no source dominates: the search keeps none, and the rows are the light from
    // shadows' own (the plain case's λ and data alike).
    for r in rows
        .iter()
        .filter(|r| r["sky"] == "overcast" && r["light"] == "shadows+sun")
    {
        assert_eq!(r["suns"], 0, "{r}");
    }
    let (a, b) = (
        find("overcast", "shadows+sun", "plain", Some(0.005)),
        find("overcast", "shadows", "plain", Some(0.005)),
    );
    assert!(
        (f(a, "rel_rmse_object") - f(b, "rel_rmse_object")).abs() < 1e-9,
        "{a} {b}"
    );
}
