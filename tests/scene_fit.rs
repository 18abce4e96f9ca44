//! Does the photo fit the modelled scene? (issue 32). The light from shadows is solved from 20
//! photos of the modelled scene (noise σ = 0.5–2 %, procedural skies and lat-long maps written by
//! `relight scene sky`, with and without one bounce of light the bundle does not have) and from 20
//! that are not (the camera moved 5 cm or turned 2°, another scene, the post moved, and real
//! photographs of another room); the scene-fit check (`relight::inverse::fit`) must tell them all
//! apart, and `relight still` must refuse a photo that does not fit unless `--force`.
//!
//! Real files: `../shared/data/real-boards/right0{1..5}.jpg`, OpenCV's sample webcam photos of a
//! hand-held checkerboard in an office (see that folder's README), scaled to the test camera's
//! 160×120.

mod common;

use relight::config::{Pipeline, TomlEdit};
use relight::env::Environment;
use relight::eval::synth::{Sensor, expose_to_srgb8};
use relight::eval::world::percentile_green;
use relight::inverse::fit::{MAX_BROAD, scene_fit};
use std::path::Path;
use std::time::Instant;

/// A photo to test, what it is, and whether it is of the modelled scene.
struct Case {
    what: String,
    matching: bool,
    photo: Vec<u8>,
}

/// The truth renderer's image of `p` under `env` (one bounce when `bounced`), exposed as a camera
/// would (white at 1.1× the 99th percentile of the brightest channel) with noise `sigma`.
fn photo(p: &Pipeline, env: &dyn Environment, bounced: bool, sigma: f32, seed: u64) -> Vec<u8> {
    use relight::eval::truth::{Quadrature, render_with};
    let truth = if bounced {
        common::one_bounce_truth(p, env, 1024)
    } else {
        let q = Quadrature::new(env, p.dome.spec().domain, 1024).unwrap();
        render_with(&p.camera, &p.scene, &q, &|_| {})
    };
    let brightest: Vec<[f32; 3]> = truth
        .without_object
        .iter()
        .map(|v| [0.0, v[0].max(v[1]).max(v[2]), 0.0])
        .collect();
    let white = 1.1 * percentile_green(&brightest, 0.99);
    let flat: Vec<f32> = truth.without_object.iter().flatten().copied().collect();
    expose_to_srgb8(
        &flat,
        &Sensor {
            white,
            noise: sigma,
            seed,
        },
    )
}

/// The small shadows scene with the camera's position moved by `dp` metres and its view turned by
/// `yaw` and `pitch` degrees about its own position.
fn moved(base: &TomlEdit, dp: [f64; 3], yaw: f64, pitch: f64) -> Pipeline {
    let get = |k: &str| -> [f64; 3] {
        let a = base.get(k).and_then(|v| v.as_array()).expect(k);
        [0, 1, 2].map(|i| a[i].as_float().expect("a float"))
    };
    let (pos, look) = (get("camera.pose.position"), get("camera.pose.look_at"));
    let d = glam::DVec3::from(look) - glam::DVec3::from(pos);
    let (r, az) = (d.truncate().length(), d.y.atan2(d.x) + yaw.to_radians());
    let el = d.z.atan2(r) + pitch.to_radians();
    let len = d.length();
    let d2 = len * glam::DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    let new_pos = glam::DVec3::from(pos) + glam::DVec3::from(dp);
    let arr =
        |v: glam::DVec3| relight::config::edit::value(&format!("[{}, {}, {}]", v.x, v.y, v.z));
    let text = base
        .clone()
        .set("camera.pose.position", arr(new_pos))
        .and_then(|e| e.set("camera.pose.look_at", arr(new_pos + d2)))
        .expect("the pose is there")
        .text();
    Pipeline::from_str(&text, Path::new("tests/moved.toml")).unwrap()
}

/// A lat-long map of the procedural sky `name`, written by `relight scene sky` as a user would make
/// a test HDRI, and opened.
fn latlong(dir: &Path, name: &str) -> Box<dyn Environment> {
    let file = dir.join(format!("{}.exr", name.replace(':', "_")));
    assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .args(["scene", "sky", name, "--width", "512", "-o"])
        .arg(&file)
        .assert()
        .success();
    relight::env::open_environment(file.to_str().unwrap()).unwrap()
}

/// A real photograph (see the module docs), grey, scaled to `w × h`.
fn real_photo(name: &str, w: u32, h: u32) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/real-boards")
        .join(name);
    let img = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle).into_raw()
}

fn cases(dir: &Path, p: &Pipeline) -> Vec<Case> {
    let base = TomlEdit::parse(&relight::demo::small_shadows_text()).unwrap();
    let sky = |n: &str| relight::env::open_environment(n).unwrap();
    let mut out = Vec::new();
    let mut add = |what: String, matching: bool, photo: Vec<u8>| {
        out.push(Case {
            what,
            matching,
            photo,
        })
    };
    // 20 photos of the modelled scene.
    let procedural = [
        "sunny:40:60",
        "sunny:15:200",
        "sunny:60:300",
        "sunset:250",
        "overcast",
        "room",
        "room:90",
        "sunny:25:120",
        "sunny:70:30",
        "sunset:120",
        "room:180",
    ];
    let sigmas = [0.005f32, 0.01, 0.02];
    let mut k = 0;
    for name in procedural {
        for bounced in [false, true] {
            if bounced && !matches!(name, "sunny:40:60" | "room" | "overcast" | "sunset:250") {
                continue;
            }
            let s = sigmas[k % 3];
            k += 1;
            let what = format!(
                "{name}, σ {:.1} %{}",
                100.0 * s,
                if bounced { ", 1 bounce" } else { "" }
            );
            add(
                what,
                true,
                photo(p, sky(name).as_ref(), bounced, s, k as u64),
            );
        }
    }
    for name in [
        "sunny:35:120",
        "room:45",
        "sunset:80",
        "sunny:50:250",
        "overcast",
    ] {
        let s = sigmas[k % 3];
        k += 1;
        let env = latlong(dir, name);
        add(
            format!("{name} lat-long map, σ {:.1} %", 100.0 * s),
            true,
            photo(p, env.as_ref(), false, s, k as u64),
        );
    }
    // 20 that are not: the camera moved or turned (photographed from there, solved with the
    // pipeline's pose), other scenes, real photographs.
    let sunny = sky("sunny:40:60");
    let room = sky("room");
    let shifts: [([f64; 3], f64, f64, &str); 10] = [
        ([0.05, 0.0, 0.0], 0.0, 0.0, "camera moved 5 cm right"),
        ([-0.05, 0.0, 0.0], 0.0, 0.0, "camera moved 5 cm left"),
        ([0.0, 0.05, 0.0], 0.0, 0.0, "camera moved 5 cm forward"),
        ([0.0, 0.0, 0.05], 0.0, 0.0, "camera moved 5 cm up"),
        ([0.0, 0.0, -0.05], 0.0, 0.0, "camera moved 5 cm down"),
        ([0.0, 0.0, 0.0], 2.0, 0.0, "camera turned 2° left"),
        ([0.0, 0.0, 0.0], -2.0, 0.0, "camera turned 2° right"),
        ([0.0, 0.0, 0.0], 0.0, 2.0, "camera turned 2° up"),
        ([0.0, 0.0, 0.0], 0.0, -2.0, "camera turned 2° down"),
        (
            [0.035, 0.0, 0.035],
            0.0,
            0.0,
            "camera moved 5 cm right and up",
        ),
    ];
    for (i, (dp, yaw, pitch, what)) in shifts.into_iter().enumerate() {
        let q = moved(&base, dp, yaw, pitch);
        let env = if i % 2 == 0 { &sunny } else { &room };
        add(
            format!(
                "{what}, {}",
                if i % 2 == 0 { "sunny:40:60" } else { "room" }
            ),
            false,
            photo(&q, env.as_ref(), false, 0.005, 100 + i as u64),
        );
    }
    let other = |text: String| Pipeline::from_str(&text, Path::new("tests/other.toml")).unwrap();
    let no_post = other(common::small_demo_text());
    add(
        "another scene: the demo's floor, no post".into(),
        false,
        photo(&no_post, sunny.as_ref(), false, 0.005, 200),
    );
    let checker = other(common::checker_with_post().text());
    add(
        "another scene: a checker floor with the post".into(),
        false,
        photo(&checker, sunny.as_ref(), false, 0.005, 201),
    );
    let post_moved = other(
        base.clone()
            .set(
                "scene.proxy.0.position",
                relight::config::edit::value("[-0.25, -0.35, 0.3]"),
            )
            .unwrap()
            .text(),
    );
    add(
        "the post moved 30 cm".into(),
        false,
        photo(&post_moved, room.as_ref(), false, 0.005, 202),
    );
    let (w, h) = p.camera.size();
    for i in 1..=7 {
        add(
            format!("real photo right0{i}.jpg (an office)"),
            false,
            real_photo(&format!("right0{i}.jpg"), w, h),
        );
    }
    out
}

/// The small shadows scene (`pipelines/shadows.toml` at 160×120) and its bundle, baked into `dir`.
fn shadow_scene(dir: &Path) -> (Pipeline, relight::bundle::Bundle) {
    let p = Pipeline::from_str(
        &relight::demo::small_shadows_text(),
        Path::new("tests/shadows.toml"),
    )
    .unwrap();
    let bundle = common::baked(&p, dir, "s.bundle");
    (p, bundle)
}

#[test]
fn the_fit_check_separates_photos_of_the_scene_from_others() {
    let dir = tempfile::tempdir().unwrap();
    let (p, bundle) = shadow_scene(dir.path());
    let t0 = Instant::now();
    let cases = cases(dir.path(), &p);
    eprintln!(
        "{} photos rendered in {:.1} s",
        cases.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut light =
        relight::assemble::shadow_light(&p, &bundle, Default::default()).expect("a shadow scene");
    eprintln!(
        "| photo | of the scene | residual | broad misfit (> 15 %) | local misfit (> 40 %) | fits |"
    );
    eprintln!("|---|---|---|---|---|---|");
    let mut wrong = Vec::new();
    let (mut most_matching, mut least_other) = ([0.0f64; 2], [f64::INFINITY; 2]);
    for c in &cases {
        let linear = relight::color::decode_srgb8(&c.photo);
        light.reset();
        let est = light.estimate(&linear);
        let fit = scene_fit(&light, &est, &linear);
        eprintln!(
            "| {} | {} | {:.1} % | {:.1} % | {:.2} % | {} |",
            c.what,
            if c.matching { "yes" } else { "no" },
            100.0 * fit.residual,
            100.0 * fit.broad,
            100.0 * fit.local,
            if fit.fits() { "yes" } else { "no" }
        );
        if c.matching {
            most_matching = [
                most_matching[0].max(fit.broad),
                most_matching[1].max(fit.local),
            ];
        } else if fit.broad > MAX_BROAD {
            least_other[0] = least_other[0].min(fit.broad);
        } else {
            least_other[1] = least_other[1].min(fit.local);
        }
        if fit.fits() != c.matching {
            wrong.push(c.what.clone());
        }
    }
    eprintln!(
        "matching photos: broad ≤ {:.1} %, local ≤ {:.2} %; others: broad ≥ {:.1} % (other \
         scenes) or local ≥ {:.2} %",
        100.0 * most_matching[0],
        100.0 * most_matching[1],
        100.0 * least_other[0],
        100.0 * least_other[1]
    );
    assert!(wrong.is_empty(), "the fit check is wrong on: {wrong:?}");
    let (matching, other) = cases.iter().partition::<Vec<&Case>, _>(|c| c.matching);
    assert_eq!(
        (matching.len(), other.len()),
        (20, 20),
        "20 photos of each kind"
    );
    still_refuses_a_photo_of_another_scene(dir.path(), &cases);
}

/// `relight still` on the real office photo refuses (non-zero exit, no output written, the misfit
/// and the causes named) and composites it with `--force`; a photo of the scene goes through.
fn still_refuses_a_photo_of_another_scene(dir: &Path, cases: &[Case]) {
    common::write(dir, "shadows.toml", &relight::demo::small_shadows_text());
    let (w, h) = (160, 120);
    let office = cases.iter().find(|c| c.what.contains("right01")).unwrap();
    relight::image_io::write_png_bytes(&dir.join("office.png"), w, h, &office.photo).unwrap();
    let still = || {
        let mut c = assert_cmd::Command::cargo_bin("relight").unwrap();
        c.current_dir(dir).arg("still").arg("shadows.toml");
        c
    };
    let out = still()
        .args(["office.png", "-o", "office-out.png"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("relight still on the office photo: {stderr}");
    assert!(!out.status.success(), "the office photo was composited");
    assert!(stderr.contains("does not match the pipeline's scene") && stderr.contains("--force"));
    assert!(
        !dir.join("office-out.png").exists(),
        "a refused photo wrote its output"
    );
    still()
        .args(["office.png", "-o", "office-out.png", "--force"])
        .assert()
        .success();
    assert!(dir.join("office-out.png").exists());
    let scene = cases.iter().find(|c| c.matching).unwrap();
    relight::image_io::write_png_bytes(&dir.join("scene.png"), w, h, &scene.photo).unwrap();
    still()
        .args(["scene.png", "-o", "scene-out.png"])
        .assert()
        .success();
    // `relight calib check` points at the region that does not fit: amber on most of the office
    // photo's observed pixels (92.7 % of 2987 misfit, measured above: 2684 drawn), on few of the
    // scene's (sunny:40:60, 1.5 %: 45 drawn, along the sun's shadow edge smeared by its cell).
    let check = |photo: &str| -> (String, usize) {
        let out = assert_cmd::Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir)
            .args(["calib", "check", "shadows.toml", photo, "-o", "check.png"])
            .output()
            .unwrap();
        assert!(out.status.success());
        let img = image::open(dir.join("check.png")).unwrap().to_rgb8();
        let amber = img
            .pixels()
            .filter(|p| p.0 == relight::composite::overlay::MISFIT)
            .count();
        (String::from_utf8_lossy(&out.stderr).into_owned(), amber)
    };
    let (said, amber) = check("office.png");
    eprintln!("calib check, office: {amber} amber pixels: {said}");
    assert!(
        said.contains("does not fit") && amber > 2000,
        "{amber}: {said}"
    );
    let (said, amber) = check("scene.png");
    eprintln!("calib check, scene: {amber} amber pixels: {said}");
    assert!(
        said.contains("fits the scene model") && amber < 100,
        "{amber}: {said}"
    );
}

/// Live (`[run] light = { kind = "shadows" }`, lossless replay with the overlay): 5 frames of the
/// scene, then 15 of the real office photo (the camera turned onto another scene). The report
/// counts the 15 misfits and dates the sustained mismatch, warns, and the overlay paints the
/// misfitting pixels amber on the office frames only.
#[test]
fn a_live_run_reports_a_sustained_mismatch_and_draws_it() {
    use common::stream::KeepAll;
    use relight::composite::overlay::MISFIT;
    use relight::pipeline::{
        Limits, Method, Pace, Policy, ProbeImage, Recorder, ReplayCamera, ReplayProbe, VideoFrame,
        run,
    };
    let dir = tempfile::tempdir().unwrap();
    let (p, bundle) = shadow_scene(dir.path());
    let (w, h) = p.camera.size();
    let scene = photo(
        &p,
        relight::env::open_environment("room").unwrap().as_ref(),
        false,
        0.005,
        1,
    );
    let office = real_photo("right01.jpg", w, h);
    let calib = relight::calib::parse_probe(
        relight::calib::DEMO_PROBE,
        Path::new("calib/demo-probe.toml"),
    )
    .unwrap();
    // A recording of the camera (the probe's frames are there because a recording has them; the
    // light from shadows does not read them).
    let rec = dir.path().join("rec");
    let probe_size = (calib.lens.width, calib.lens.height);
    let mut r = Recorder::create(&rec, (w, h), probe_size).unwrap();
    let mut f = VideoFrame::new(w, h);
    let mut img = ProbeImage::new(probe_size.0, probe_size.1);
    for k in 0..20u64 {
        f.seq = k;
        f.timestamp_ns = k * 33_333_333;
        f.data.clone_from(if k < 5 { &scene } else { &office });
        r.camera(&f).unwrap();
        img.timestamp_ns = f.timestamp_ns;
        r.probe(&img).unwrap();
    }
    drop(r);
    let light =
        relight::assemble::shadow_light(&p, &bundle, Default::default()).expect("a shadow scene");
    let sampler = relight::probe::ProbeSampler::new(&calib, bundle.dome());
    let energy = relight::prune::cell_energy(&bundle);
    let plan = relight::composite::CompositePlan::new(&bundle);
    let m = Method {
        light: relight::pipeline::LightInput::Shadows(&light),
        overlay: true,
        ..Method::plain(&bundle, &sampler, &energy, &plan)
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
    let s = report.shadows.clone().expect("solves reported");
    eprintln!(
        "{} solves, {} did not fit, mismatch since {:?} s; warnings: {:?}",
        s.solves, s.misfit_solves, s.mismatch_since_s, report.warnings
    );
    assert_eq!((s.solves, s.misfit_solves), (20, 15));
    // From the first office frame, the sixth: its recorded time.
    let since = s.mismatch_since_s.expect("a sustained mismatch");
    assert!(
        (since - 5.0 * 0.033_333_333).abs() < 1e-6,
        "since {since} s"
    );
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("did not fit the modelled scene")),
        "{:?}",
        report.warnings
    );
    let amber = |frame: &[u8]| frame.chunks_exact(3).filter(|c| *c == MISFIT).count();
    let frames = got.frames();
    assert_eq!(frames.len(), 20);
    for (k, fr) in frames.iter().enumerate() {
        let n = amber(fr);
        // The office frames: most of the ~3000 observed pixels misfit (92 % measured above).
        assert_eq!(n == 0, k < 5, "frame {k}: {n} amber pixels");
    }
}
