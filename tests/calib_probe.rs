//! `relight calib probe` (issue 15): a levelled probe's turn about the vertical from the sun, on
//! the light-from-shadows scene (`pipelines/shadows.toml`: a real post on a grey floor) — the
//! camera frame rendered by the truth renderer, the probe's frame rendered through a calibration
//! turned by a known angle, the tool given the unturned one.

use assert_cmd::Command;
use glam::DMat3;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::demo::SHADOWS_PIPELINE;
use relight::env::open_environment;
use relight::eval::synth::{Sensor, expose_to_srgb8, render_probe};
use relight::eval::truth::{Quadrature, render_without_object};
use std::path::Path;

fn angle_deg(a: &DMat3, b: &DMat3) -> f64 {
    let d = *a * b.transpose();
    ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn calib_probe_finds_the_probes_turn_from_the_sun() {
    let dir = tempfile::tempdir().unwrap();
    let pipeline = dir.path().join("shadows.toml");
    std::fs::write(&pipeline, SHADOWS_PIPELINE).unwrap();
    let p = Pipeline::load(&pipeline).unwrap();
    let env = open_environment("sunny:40:60").unwrap();
    let q = Quadrature::new(env.as_ref(), p.dome.spec().domain, 1024).unwrap();
    let linear = render_without_object(&p.camera, &p.scene, &q);
    let white = 1.1 * relight::eval::world::percentile_green(&linear, 0.99);
    let flat: Vec<f32> = linear.iter().flatten().copied().collect();
    let rgb = expose_to_srgb8(
        &flat,
        &Sensor {
            white,
            noise: 0.01,
            seed: 3,
        },
    );
    let (w, h) = p.camera.size();
    let camera = dir.path().join("camera.png");
    relight::image_io::write_png_bytes(&camera, w, h, &rgb).unwrap();
    let nominal = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    // Near 0° too, where the search's ties wrap round the turn.
    for turn in [7.0f64, -23.0, 0.3] {
        let mut truth = nominal.clone();
        truth.to_scene = DMat3::from_rotation_z(turn.to_radians()) * nominal.to_scene;
        let px = render_probe(env.as_ref(), &truth, 2);
        let probe = dir.path().join("probe.exr");
        let texels: Vec<[f32; 3]> = px.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        relight::image_io::write_exr_layers(
            &probe,
            truth.lens.width,
            truth.lens.height,
            &[("rgb", &texels)],
        )
        .unwrap();
        let out = dir.path().join("probe.toml");
        let run = Command::cargo_bin("relight")
            .unwrap()
            .args(["calib", "probe"])
            .arg(&pipeline)
            .arg(&camera)
            .arg(&probe)
            .arg("-o")
            .arg(&out)
            .assert()
            .success();
        let stderr = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
        eprintln!("{stderr}");
        let fixed = relight::calib::load_probe(&out).unwrap();
        let err = angle_deg(&fixed.to_scene, &truth.to_scene);
        // Measured 0.02° for +7° and −23° (+6.98°, −23.02°; the 0.02° search step). Bound 0.3°,
        // 15×, a thirtieth of a 400-cell dome's cell; a turn of the wrong sign is off by 14°.
        assert!(err < 0.3, "turn {turn}°: off by {err}° ({stderr})");
    }
    // No occluder in the scene: nothing to fit to.
    let demo = dir.path().join("demo.toml");
    std::fs::write(&demo, relight::demo::DEMO_PIPELINE).unwrap();
    let (dw, dh) = Pipeline::load(&demo).unwrap().camera.size();
    let grey = dir.path().join("grey.png");
    relight::image_io::write_png_bytes(&grey, dw, dh, &vec![128u8; (dw * dh * 3) as usize])
        .unwrap();
    let err = Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "probe"])
        .arg(&demo)
        .arg(&grey)
        .arg(dir.path().join("probe.exr"))
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(stderr.contains("no [[scene.proxy]]"), "{stderr}");
}
