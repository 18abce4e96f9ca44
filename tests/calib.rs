//! Calibration loads from our TOML and from OpenCV's FileStorage YAML and JSON.

use relight::calib::{load_probe, read_intrinsics};
use relight::lens::LensModel;
use std::path::Path;

#[test]
fn opencv_yaml_camera_matrix_and_distortion() {
    let cv = read_intrinsics(Path::new("calib/examples/camera-opencv.yml")).expect("yaml");
    assert_eq!((cv.width, cv.height), (640, 480));
    assert_eq!(cv.camera_matrix[0], 540.0);
    assert_eq!(cv.camera_matrix[2], 321.0);
    assert_eq!(cv.camera_matrix[5], 238.5);
    assert_eq!(cv.distortion, vec![-0.06, 0.012, 0.0005, -0.0003, 0.0]);
}

#[test]
fn opencv_json_fisheye_probe() {
    let cv = read_intrinsics(Path::new("calib/examples/probe-opencv.json")).expect("json");
    assert_eq!((cv.width, cv.height), (512, 512));
    assert_eq!(cv.distortion.len(), 4);
    // Loaded directly, an OpenCV file is a Kannala–Brandt probe looking up.
    let probe = load_probe(Path::new("calib/examples/probe-opencv.json")).expect("probe");
    assert!(matches!(probe.lens.model, LensModel::Fisheye(_)));
    assert!((probe.to_scene.z_axis - glam::DVec3::Z).length() < 1e-12);
}

#[test]
fn our_toml_files_load() {
    let probe = load_probe(Path::new("calib/demo-probe.toml")).expect("probe");
    assert_eq!(probe.lens.width, 512);
    // Image "up" (camera −y) faces scene +y.
    assert!((probe.to_scene * glam::DVec3::NEG_Y - glam::DVec3::Y).length() < 1e-12);
    // A TOML file that points at an OpenCV file.
    let cam = load_probe(Path::new("calib/demo-camera.toml")).expect("camera");
    assert!(matches!(cam.lens.model, LensModel::Pinhole(_)));
    // The same camera as pipelines/demo.toml's inline lens, once OpenCV's pixel centres are moved
    // to relight's (+0.5).
    let demo = relight::config::Pipeline::demo().unwrap();
    assert_eq!(cam.lens, demo.camera.lens);
    assert_eq!(cam.lens.width, 640);
}

#[test]
fn calibration_errors_name_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("no-k.yml");
    std::fs::write(&p, "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n").unwrap();
    let e = read_intrinsics(&p).unwrap_err().to_string();
    assert!(
        e.contains("no-k.yml") && e.contains("camera matrix") && e.contains("camera_matrix"),
        "{e}"
    );
    let p = dir.path().join("typo.toml");
    std::fs::write(
        &p,
        "[lens]\nmodel = \"equidistant\"\nwidth = 10\nheight = 10\nfx = 1.0\nfy = 1.0\nfov = 180.0\n\
         [orientation]\noptical_axis = [0.0, 0.0, 1.0]\nimage_up = [0.0, 1.0, 0.0]\n",
    )
    .unwrap();
    let e = load_probe(&p).unwrap_err().to_string();
    assert!(e.contains("typo.toml") && e.contains("fov"), "{e}");
    let e = load_probe(&dir.path().join("missing.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.toml"), "{e}");
}
