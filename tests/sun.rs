//! The sun (and lamps) as sources of their own (issue 13): found in the probe where the sky has
//! them, traced as disks, and checked against the physics of a disk and the truth renderer.

mod common;

use glam::DVec3;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::env::{Environment, ProceduralSky, Sun};
use relight::eval::synth::render_probe;
use relight::sun::{SunDetector, SunFrames, SunRule};
use std::path::Path;

fn probe() -> relight::calib::ProbeCalib {
    parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap()
}

/// Every disk of a procedural sky is found where it is, as large and as bright as it is; a sky
/// with none, a black frame and a broken one give none.
#[test]
fn suns_and_lamps_are_found_where_they_are() {
    let calib = probe();
    let d = SunDetector::new(&calib, SunRule::default());
    let (mut worst_deg, mut worst_radius, mut worst_power) = (0.0f64, 0.0f64, 0.0f64);
    for name in [
        "sunny:40:60",
        "sunny:15:200",
        "sunny:70:310",
        "room",
        "room:45",
    ] {
        let sky = ProceduralSky::parse(name).unwrap();
        let frame = render_probe(&sky, &calib, 2);
        let mut rest = Vec::new();
        let found = d.detect_all(&frame, 8, &mut rest);
        let disks = sky.disks();
        assert_eq!(found.len(), disks.len(), "{name}");
        for g in &found {
            let t = disks
                .iter()
                .min_by(|a, b| {
                    a.direction
                        .angle_between(g.sun.direction)
                        .total_cmp(&b.direction.angle_between(g.sun.direction))
                })
                .unwrap();
            let off = t.direction.angle_between(g.sun.direction).to_degrees();
            let radius = (g.sun.radius / t.radius - 1.0).abs();
            let power = (g.sun.radiance.y * g.sun.solid_angle() / (t.radiance.y * t.solid_angle())
                - 1.0)
                .abs();
            worst_deg = worst_deg.max(off);
            worst_radius = worst_radius.max(radius);
            worst_power = worst_power.max(power);
            // Measured: 0.015°, 5.2 %, under 0.01 %. Bounds: the centroid to a seventh of a probe
            // pixel (about 0.35° here), the radius (a sun a pixel and a half across) to 3x what
            // was measured, the power to 10 % (what lies within a degree of the disk counts as
            // its: the clear sky's aureole).
            assert!(off < 0.05, "{name}: {off}° off");
            assert!(
                radius < 0.15,
                "{name}: radius {} against {}",
                g.sun.radius,
                t.radius
            );
            assert!(power < 0.1, "{name}: power off by {power}");
        }
        // What is left for the dome has no source in it.
        assert!(d.detect(&rest).is_none(), "{name}: something left");
    }
    eprintln!(
        "worst: direction {worst_deg:.4}°, radius {:.2} %, power {:.2} %",
        100.0 * worst_radius,
        100.0 * worst_power
    );
    let overcast = render_probe(&ProceduralSky::overcast(), &calib, 2);
    assert!(d.detect(&overcast).is_none(), "overcast has no sun");
    let n = overcast.len();
    assert!(d.detect(&vec![0.0; n]).is_none(), "a black frame");
    assert!(d.detect(&vec![f32::NAN; n]).is_none(), "a broken frame");
    // One broken pixel inside the sun does not hide it.
    let sky = ProceduralSky::parse("sunny:40:60").unwrap();
    let mut frame = render_probe(&sky, &calib, 2);
    let g = d.detect(&frame).unwrap();
    let i = g.pixels[0] as usize;
    frame[3 * i] = f32::INFINITY;
    let again = d.detect(&frame).expect("still a sun");
    assert!(
        again
            .sun
            .direction
            .angle_between(g.sun.direction)
            .to_degrees()
            < 0.2
    );
}

/// The disk's transport is physics: nothing above a disk's unoccluded light (`|D| cos θ / π`
/// on the ground), shadow only where light was (`0 ≤ D ≤ Tˢ`), the ground's open pixels at that
/// value, umbra and penumbra present; and against the truth renderer under a sky that holds the
/// disk alone, the same image (its 32² directions against our 16²: penumbra steps, bounded).
#[test]
fn a_disks_frames_are_its_transport() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let b = common::baked(&p, dir.path(), "s.bundle");
    let sun = ProceduralSky::parse("sunny:40:60").unwrap().sun.unwrap();
    let f = SunFrames::render(&p.camera, &p.scene, &b, &sun, 16);
    let open = sun.solid_angle() * sun.direction.z / std::f64::consts::PI;
    let (mut umbra, mut penumbra, mut lit) = (0, 0, 0);
    for (&s, &d) in f.unshadowed.iter().zip(&f.shadow) {
        let (s, d) = (f64::from(s), f64::from(d));
        // f32 storage: 1e-6 relative.
        assert!(s <= open * (1.0 + 1e-5) && d >= -1e-9 && d <= s * (1.0 + 1e-6) + 1e-12);
        if (s - open).abs() < 1e-4 * open {
            lit += 1;
        }
        if d > 0.99 * s && s > 0.0 {
            umbra += 1;
        } else if d > 0.01 * s {
            penumbra += 1;
        }
    }
    eprintln!(
        "{lit} open, {umbra} umbra, {penumbra} penumbra of {}",
        f.shadow.len()
    );
    assert!(lit > f.shadow.len() / 4 && umbra > 50 && penumbra > 20);
    assert!(
        f.object
            .iter()
            .all(|&t| f64::from(t) <= sun.solid_angle() / std::f64::consts::PI * 1.00001)
    );
    // Against the truth renderer: a black sky with this disk alone (as a lamp: a sun brings its
    // glow).
    let alone = ProceduralSky {
        name: "sun alone".into(),
        sun: None,
        lamps: vec![Sun {
            radiance: DVec3::splat(1e4),
            ..sun
        }],
        zenith: DVec3::ZERO,
        horizon: DVec3::ZERO,
        overcast: false,
    };
    let truth = relight::eval::truth::render_truth(
        &p.camera,
        &p.scene,
        &alone,
        relight::dome::Domain::UpperHemisphere,
        4096,
        &|_| {},
    )
    .unwrap();
    let mut sums = relight::blend::BlendSums {
        object: vec![[0.0; 3]; f.object.len()],
        unshadowed: vec![[0.0; 3]; f.unshadowed.len()],
        shadow: vec![[0.0; 3]; f.shadow.len()],
        object_radiance: Vec::new(),
    };
    f.add_to(glam::Vec3::splat(1e4), &mut sums);
    // Several sources in one pass: the same floats as one pass each, in order.
    let other = SunFrames::render(
        &p.camera,
        &p.scene,
        &b,
        &Sun {
            direction: DVec3::new(0.3, -0.5, 0.8).normalize(),
            radius: 0.02,
            ..sun
        },
        8,
    );
    let (la, lb) = (
        glam::Vec3::new(1.0, 2.0, 3.0),
        glam::Vec3::new(0.5, 0.25, 4.0),
    );
    let (mut one, mut each) = (sums.clone(), sums.clone());
    SunFrames::add_all(&[(&f, la), (&other, lb)], &mut one);
    f.add_to(la, &mut each);
    other.add_to(lb, &mut each);
    assert!(one == each, "add_all against add_to in turn");
    let (mut se, mut ss, mut worst) = (0.0f64, 0.0f64, 0.0f64);
    for (k, &px) in b.region().influence.pixels.iter().enumerate() {
        let a = b.albedo(true, k)[1];
        let ours = f64::from(a * (sums.unshadowed[k][1] - sums.shadow[k][1]));
        let want = f64::from(truth.with_object[px as usize][1]);
        se += (ours - want).powi(2);
        ss += want.powi(2);
        worst = worst.max((ours - want).abs() / want.max(1e-9));
        // Fully lit: the same number (f32 sums).
        if sums.shadow[k][1] == 0.0 && want > 0.0 {
            assert!(
                (ours / want - 1.0).abs() < 1e-4,
                "pixel {px}: {ours} against {want}"
            );
        }
    }
    let rel = (se / ss).sqrt();
    eprintln!("against the truth renderer: relative RMSE {rel:.4}, worst pixel {worst:.3}");
    // Measured 0.06 % (0.13 % against the truth's earlier 8 × 8 directions): penumbra pixels,
    // where the truth's directions step by 1/1024 and ours by 1/256. Bound 3.3× that, the
    // earlier truth's error and a half: the steps' share moves with the disk's jitter.
    assert!(rel < 0.002, "{rel}");
}

/// `[run] sun` from the command line on the small demo: lossless (traced on the updating thread)
/// and live (a background stage); the report says how many sources each update blended as disks
/// and how often they were traced. Bad settings and combinations are refused by name.
#[test]
fn relight_run_with_the_sun() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo()
        .add_toml("run.sun", "{ retrace-deg = 0.1, side = 8 }")
        // A 10-minute day: the default 20 s one moves the sun faster than a trace can follow.
        .set("run.day_period_s", 600.0)
        .text();
    common::write(dir.path(), "sun.toml", &text);
    for (policy, limit) in [
        ("lossless", ["--frames", "40"]),
        ("live", ["--duration", "4"]),
    ] {
        let report = dir.path().join(format!("{policy}.json"));
        let out = assert_cmd::Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir.path())
            .args(["run", "sun.toml", "--policy", policy])
            .args(limit)
            .args(["--report", report.to_str().unwrap()])
            .assert()
            .success();
        let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(stderr.contains("sun: "), "{stderr}");
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        // The synthetic day starts under a sun: it is found and traced (once per 0.1° it moves),
        // and blended in most updates.
        let (mean, traces) = (
            r["sun_sources_mean"].as_f64().unwrap(),
            r["sun_traces"].as_u64().unwrap(),
        );
        eprintln!("{policy}: {mean:.2} sources per update, {traces} traces; {stderr}");
        assert!(mean > 0.3 && traces >= 1, "{policy}: {mean} {traces}");
        if policy == "live" {
            assert!(r["sun_trace_seconds"].as_f64().unwrap() > 0.0);
        }
    }
    let parse = |f: common::Fixture| {
        relight::config::Pipeline::from_str(&f.text(), Path::new("s.toml"))
            .unwrap_err()
            .to_string()
    };
    let e = parse(common::Fixture::small_demo().add_toml("run.sun", "{ retrace-deg = -1 }"));
    assert!(
        e.contains("s.toml") && e.contains("retrace-deg = -1"),
        "{e}"
    );
    let e = parse(common::Fixture::small_demo().add_toml("run.sun", "{ side = 0 }"));
    assert!(e.contains("side = 0"), "{e}");
    let e = parse(
        common::Fixture::small_demo()
            .add_toml("run.sun", "{}")
            .add_toml("run.temporal", "{ max-error = 0.005, refresh-every = 256 }"),
    );
    assert!(e.contains("sun") && e.contains("temporal"), "{e}");
    let e = parse(common::Fixture::small_demo().add_toml("run.sun", "{ side = 16, sharp = 1 }"));
    assert!(e.contains("sharp"), "{e}");
}

/// `relight demo --sun` on the small demo: the report's accuracy rows name the method with the
/// sun, and its error under a sun is below the plain method's; with `--light shadows` (no probe)
/// it is refused.
#[test]
fn relight_demo_with_sun() {
    let dir = tempfile::tempdir().unwrap();
    common::write(dir.path(), "small.toml", &common::small_demo_text());
    let mut errors = Vec::new();
    for sun in [false, true] {
        let out = dir.path().join(if sun { "with" } else { "without" });
        let mut cmd = assert_cmd::Command::cargo_bin("relight").unwrap();
        cmd.current_dir(dir.path()).args([
            "demo",
            "--pipeline",
            "small.toml",
            "--sky",
            "sunny:40:60",
            "--frames",
            "2",
            "--scored",
            "1",
            "--truth-cells",
            "4096",
            "--out",
            out.to_str().unwrap(),
        ]);
        if sun {
            cmd.arg("--sun");
        }
        cmd.assert().success();
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        let want = if sun { "pruned+sun" } else { "pruned" };
        let row = r["accuracy"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["method"] == want)
            .unwrap_or_else(|| panic!("no {want} row: {r}"))
            .clone();
        errors.push(row["rel_rmse_vs_truth"].as_f64().unwrap());
    }
    eprintln!(
        "sunny region error: without the sun {:.4}, with {:.4}",
        errors[0], errors[1]
    );
    // As in tests/accuracy.rs (5.26 % against 0.62 % there): at most half.
    assert!(errors[1] < 0.5 * errors[0], "{errors:?}");
    // With the light from shadows the suns are found in the camera frame's shadows (issue 29; it
    // was refused before): the run says so and scores its disks' blend. Its accuracy is held by
    // tests/shadows.rs (the bench and `relight still`).
    let out = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args([
            "demo",
            "--sun",
            "--light",
            "shadows",
            "--frames",
            "1",
            "--out",
            "shadows-sun",
        ])
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        stderr.contains("real shadows' dominant small sources"),
        "{stderr}"
    );
    let r: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("shadows-sun").join("report.json")).unwrap(),
    )
    .unwrap();
    assert!(
        r["accuracy"]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a["method"] == "pruned+sun"
                && a["rel_rmse_vs_truth"].as_f64().unwrap().is_finite()),
        "{r}"
    );
}
