//! `relight calib check` (issue 15): on a frame the truth renderer draws, the overlay's
//! silhouette lies on the object and its shadow outline on the shadow's edge when the pipeline's
//! pose is right; with the pose off by 1.8° they miss, measurably.

mod common;

use assert_cmd::Command;
use relight::composite::overlay::{SHADOW_OUTLINE, SILHOUETTE};
use relight::config::Pipeline;
use std::path::Path;

/// Of the overlay's pixels of `colour` in `png`, the fraction for which `on(pixel)` holds.
fn fraction_on(png: &Path, colour: [u8; 3], on: &dyn Fn(usize) -> bool) -> (f64, usize) {
    let img = image::open(png).unwrap().to_rgb8();
    let px: Vec<usize> = img
        .pixels()
        .enumerate()
        .filter(|(_, p)| p.0 == colour)
        .map(|(i, _)| i)
        .collect();
    let hits = px.iter().filter(|&&p| on(p)).count();
    (hits as f64 / px.len().max(1) as f64, px.len())
}

#[test]
fn the_check_overlay_sits_on_the_frame_when_the_pose_is_right() {
    let dir = tempfile::tempdir().unwrap();
    let right = common::Fixture::small_demo().text();
    // The camera aimed 7 cm to the side at 2.5 m: 1.6°, a few pixels at 160x120.
    let wrong = common::Fixture::small_demo()
        .set_toml("camera.pose.look_at", "[0.12, 0.0, 0.22]")
        .text();
    for (name, text) in [("right", &right), ("wrong", &wrong)] {
        std::fs::write(dir.path().join(format!("{name}.toml")), text).unwrap();
    }
    // The frame: the truth renderer with the right pose, under the sun the check predicts.
    let p = Pipeline::from_str(&right, &dir.path().join("right.toml")).unwrap();
    let env = relight::env::open_environment("sunny:40:60").unwrap();
    let t = relight::eval::truth::render_truth(
        &p.camera,
        &p.scene,
        env.as_ref(),
        p.dome.spec().domain,
        4096,
        &|_| {},
    )
    .unwrap();
    let (w, h) = p.camera.size();
    let frame = dir.path().join("frame.png");
    relight::image_io::write_png(&frame, w, h, &t.with_object, 1.0).unwrap();
    let lum = |v: [f32; 3]| 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2];
    // On the object: the right camera's ray through the pixel centre hits it (the frame's own
    // geometry).
    let origin = p.camera.position.as_vec3();
    let object: Vec<bool> = (0..w * h)
        .map(|i| {
            let c = glam::DVec2::new(f64::from(i % w) + 0.5, f64::from(i / w) + 0.5);
            p.camera.ray(c).is_some_and(|d| {
                p.scene
                    .intersect(origin, d, true)
                    .is_some_and(|hit| matches!(hit.kind, relight::scene::SurfaceKind::Object(_)))
            })
        })
        .collect();
    let on_object = |p: usize| object[p];
    // At the shadow's edge: within a pixel of a pixel whose ratio is below 0.8 and of one above
    // it.
    let ratio = |p: usize| lum(t.with_object[p]) / lum(t.without_object[p]).max(1e-6);
    let near_edge = |p: usize| {
        let (x, y) = ((p % w as usize) as i64, (p / w as usize) as i64);
        let (mut below, mut above) = (false, false);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u >= i64::from(w) || v >= i64::from(h) {
                    continue;
                }
                let q = (v * i64::from(w) + u) as usize;
                if on_object(q) {
                    continue;
                }
                let r = ratio(q);
                below |= r < 0.8;
                above |= r >= 0.8;
            }
        }
        below && above
    };
    let mut measured = Vec::new();
    for name in ["right", "wrong"] {
        let out = dir.path().join(format!("{name}.png"));
        Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir.path())
            .args(["calib", "check", &format!("{name}.toml"), "frame.png", "-o"])
            .arg(&out)
            .assert()
            .success();
        let (s, ns) = fraction_on(&out, SILHOUETTE, &on_object);
        let (e, ne) = fraction_on(&out, SHADOW_OUTLINE, &near_edge);
        eprintln!(
            "{name}: {:.1} % of {ns} silhouette pixels on the object, {:.1} % of {ne} shadow-outline pixels at the shadow's edge",
            100.0 * s,
            100.0 * e
        );
        assert!(ns > 50 && ne > 50, "{name}: too little drawn");
        measured.push((s, e));
    }
    let ((s_right, e_right), (s_wrong, e_wrong)) = (measured[0], measured[1]);
    // Right pose: the outlines are the frame's own edges (measured 100 % and 82 %: the truth
    // renderer's sun has its own penumbra, so its 0.8 contour wanders by a pixel; bounds 0.9× and
    // 0.85× of that).
    assert!(
        s_right >= 0.9 && e_right >= 0.7,
        "right pose: {s_right}, {e_right}"
    );
    // Off by 1.6°: both miss (measured 44 % and 42 %, half the right pose's); the bound asks for
    // a fifth fewer on target.
    assert!(
        s_wrong <= 0.8 * s_right,
        "wrong pose silhouette {s_wrong} vs {s_right}"
    );
    assert!(
        e_wrong <= 0.8 * e_right,
        "wrong pose shadow {e_wrong} vs {e_right}"
    );
}

/// `relight calib radiometry` on frame pairs of the synthetic day (the camera's 8-bit frames and
/// the probe's bracketed HDR, both in units of the camera's white, so that the true factor is 1):
/// the fit finds 1 within the light model's own error, and exactly twice as much when the probe
/// images are half as bright (the fit is linear in the probe); a directory without pairs is
/// refused with the counts.
#[test]
fn radiometry_recovers_the_probe_to_camera_scale() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo().text();
    let file = dir.path().join("p.toml");
    std::fs::write(&file, &text).unwrap();
    let p = Pipeline::from_str(&text, &file).unwrap();
    let calib = relight::calib::parse_probe(
        relight::calib::DEMO_PROBE,
        Path::new("calib/demo-probe.toml"),
    )
    .unwrap();
    let day = relight::eval::synthetic::SyntheticDay::new(
        &p.camera,
        &p.scene,
        p.dome.spec().domain,
        &calib,
        3,
        3.0,
    )
    .unwrap();
    let (w, h) = p.camera.size();
    let (pw, ph) = (calib.lens.width, calib.lens.height);
    let fit = |name: &str, probe_gain: f32| {
        let pairs = dir.path().join(name);
        std::fs::create_dir(&pairs).unwrap();
        for k in 0..3 {
            let t = f64::from(k);
            let mut cam = vec![0u8; 3 * (w * h) as usize];
            day.camera_at(t, &mut cam);
            relight::image_io::write_png_bytes(&pairs.join(format!("camera-{k}.png")), w, h, &cam)
                .unwrap();
            let mut probe = vec![0f32; 3 * (pw * ph) as usize];
            day.probe_at(t, &mut probe);
            let px: Vec<[f32; 3]> = probe
                .chunks_exact(3)
                .map(|c| [c[0] * probe_gain, c[1] * probe_gain, c[2] * probe_gain])
                .collect();
            relight::image_io::write_exr_layers(
                &pairs.join(format!("probe-{k}.exr")),
                pw,
                ph,
                &[("rgb", &px)],
            )
            .unwrap();
        }
        let json = dir.path().join(format!("{name}.json"));
        Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir.path())
            .args(["calib", "radiometry", "p.toml"])
            .arg(&pairs)
            .arg("--json")
            .arg(&json)
            .assert()
            .success();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap();
        let f: Vec<f64> = (0..3).map(|c| v["factor"][c].as_f64().unwrap()).collect();
        let r: Vec<f64> = (0..3).map(|c| v["residual"][c].as_f64().unwrap()).collect();
        eprintln!("{name}: factor {f:?}, residual {r:?}");
        (f, r)
    };
    let (f1, r1) = fit("as-taken", 1.0);
    let (f2, _) = fit("half", 0.5);
    for c in 0..3 {
        // The light model (400 cells, 8-bit camera, the probe's own noise) against the truth
        // renderer's frames: measured 0.978–0.989, residual 1.7–2.1 %; bounds about 2.5× those.
        assert!((f1[c] - 1.0).abs() < 0.06, "channel {c}: factor {}", f1[c]);
        assert!(r1[c] < 0.05, "channel {c}: residual {}", r1[c]);
        // Linear in the probe: a half-bright probe needs exactly twice the factor (the probe's
        // 8-bit saturation level is above every value here).
        assert!(
            (f2[c] / f1[c] - 2.0).abs() < 1e-3,
            "channel {c}: {} / {}",
            f2[c],
            f1[c]
        );
    }
    std::fs::create_dir(dir.path().join("empty")).unwrap();
    let out = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["calib", "radiometry", "p.toml", "empty"])
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(err.contains("found 0 camera and 0 probe frames"), "{err}");
}

/// `relight run --overlay`: the output frames carry the silhouette and the shadow's outline, and
/// nothing else changes (a lossless run of the small demo with and without it, frame by frame).
#[test]
fn run_overlay_draws_the_outlines_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    for (name, flag) in [("plain", false), ("overlay", true)] {
        let text = common::Fixture::small_demo()
            .set_toml(
                "run.sink",
                &format!("{{ kind = \"png\", dir = \"{name}\" }}"),
            )
            .set("run.policy", "lossless")
            .text();
        std::fs::write(dir.path().join(format!("{name}.toml")), text).unwrap();
        let mut cmd = Command::cargo_bin("relight").unwrap();
        cmd.current_dir(dir.path())
            .args(["run", &format!("{name}.toml"), "--frames", "12"]);
        if flag {
            cmd.arg("--overlay");
        }
        cmd.assert().success();
    }
    let mut frames = std::fs::read_dir(dir.path().join("overlay"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect::<Vec<_>>();
    frames.sort();
    assert!(frames.len() >= 10, "{frames:?}");
    for f in &frames[frames.len() - 3..] {
        let a = image::open(dir.path().join("plain").join(f))
            .unwrap()
            .to_rgb8();
        let b = image::open(dir.path().join("overlay").join(f))
            .unwrap()
            .to_rgb8();
        let (mut cyan, mut magenta) = (0, 0);
        for (p, q) in a.pixels().zip(b.pixels()) {
            if p != q {
                assert!(
                    q.0 == SILHOUETTE || q.0 == SHADOW_OUTLINE,
                    "{f:?}: a pixel changed to {:?}",
                    q.0
                );
            }
            cyan += usize::from(q.0 == SILHOUETTE);
            magenta += usize::from(q.0 == SHADOW_OUTLINE);
        }
        assert!(
            cyan > 100 && magenta > 50,
            "{f:?}: {cyan} / {magenta} drawn"
        );
    }
}
