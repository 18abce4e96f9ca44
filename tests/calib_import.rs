//! The OpenCV import against files OpenCV's own `FileStorage` wrote (YAML and JSON, pinhole and
//! fisheye; `tests/data/opencv/make.py`), and rays OpenCV itself computed for their pixels.

use glam::{DVec2, DVec3};
use relight::calib::{read_intrinsics, resolve_lens};
use relight::lens::{Lens, LensKind, LensSpec};
use std::path::Path;

const DIR: &str = "tests/data/opencv";

fn rays() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(format!("{DIR}/rays.json")).unwrap()).unwrap()
}

fn points(v: &serde_json::Value) -> Vec<DVec2> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| DVec2::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect()
}

/// A lens spec that takes everything from the OpenCV file `name`.
fn import(model: LensKind, name: &str) -> Result<Lens, relight::calib::CalibError> {
    let spec = LensSpec {
        fov_deg: Some(200.0),
        ..LensSpec::from_opencv(model, name)
    };
    // The OpenCV file is named relative to the file the spec came from.
    resolve_lens(&spec, &Path::new(DIR).join("pipeline.toml"))
}

/// Both directions against OpenCV for OpenCV pixel `px` and OpenCV's undistorted point `(x, y, 1)`
/// (make.py checked that OpenCV's own round trip returns `px`): the angle between relight's ray and
/// OpenCV's, and the distance between relight's projection of OpenCV's ray and the pixel.
fn ray_error(lens: &Lens, px: DVec2, cv: DVec2) -> f64 {
    // OpenCV's pixel (i, j) is relight's (i + ½, j + ½).
    let centre = px + DVec2::splat(0.5);
    let theirs = DVec3::new(cv.x, cv.y, 1.0).normalize();
    let ours = lens.unproject(centre).expect("pixel inside the lens");
    let back = lens.project(theirs).expect("OpenCV's ray projects");
    let px_err = (back - centre).length();
    assert!(
        px_err < PX_TOL,
        "projection {back} is {px_err:e} px from {centre}"
    );
    ours.normalize().angle_between(theirs)
}

// The lens formulas agree with OpenCV to ≈ 1e-12 rad (double rounding and OpenCV's iterative
// undistortion at 1e-15); 1e-9 rad is 1e-7 px at these focal lengths, and the half-pixel import
// error this guards against is 1e-3 rad (0.5 px).
const RAY_TOL: f64 = 1e-9;
/// Same, in pixels of the forward direction.
const PX_TOL: f64 = 1e-7;

#[test]
fn pinhole_rays_match_opencv_yaml_and_json() {
    let r = rays();
    let px = points(&r["pixels"]);
    for name in ["pinhole5", "pinhole14"] {
        let cv = points(&r[name]);
        for ext in ["yml", "json"] {
            let lens = import(LensKind::Pinhole, &format!("{name}.{ext}")).expect(name);
            for (p, c) in px.iter().zip(&cv) {
                let e = ray_error(&lens, *p, *c);
                assert!(e < RAY_TOL, "{name}.{ext} pixel {p}: {e:e} rad from OpenCV");
            }
        }
    }
}

#[test]
fn fisheye_rays_match_opencv_yaml_and_json() {
    let r = rays();
    let px = points(&r["fisheye_pixels"]);
    let cv = points(&r["fisheye"]);
    for ext in ["yml", "json"] {
        let lens = import(LensKind::KannalaBrandt, &format!("fisheye.{ext}")).expect("fisheye");
        for (p, c) in px.iter().zip(&cv) {
            let e = ray_error(&lens, *p, *c);
            assert!(
                e < RAY_TOL,
                "fisheye.{ext} pixel {p}: {e:e} rad from OpenCV"
            );
        }
    }
}

#[test]
fn json_and_yaml_read_the_same_bits() {
    // serde_json reads shortest-round-trip decimals exactly only with `float_roundtrip`.
    for name in ["pinhole5", "fisheye"] {
        let y = read_intrinsics(&Path::new(DIR).join(format!("{name}.yml"))).unwrap();
        let j = read_intrinsics(&Path::new(DIR).join(format!("{name}.json"))).unwrap();
        assert_eq!(y, j, "{name}");
    }
}

#[test]
fn skew_is_refused_not_dropped() {
    for ext in ["yml", "json"] {
        let e = read_intrinsics(&Path::new(DIR).join(format!("fisheye_skew.{ext}")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("skew") && e.contains("fisheye_skew"), "{e}");
    }
}

fn write_yaml(dir: &Path, name: &str, body: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n{body}"),
    )
    .unwrap();
    p
}

const K_OK: &str = "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 540., 0., 320., 0., 540., 240., 0., 0., 1. ]\n";

#[test]
fn a_missing_distortion_key_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_yaml(
        dir.path(),
        "misnamed.yml",
        &format!("{K_OK}dist_coefs: [ 0.1, 0., 0., 0., 0. ]\n"),
    );
    let e = read_intrinsics(&p).unwrap_err().to_string();
    assert!(
        e.contains("misnamed.yml") && e.contains("distortion"),
        "{e}"
    );
}

#[test]
fn distortion_lengths_opencv_rejects_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    for n in [1usize, 2, 3, 6, 7, 9, 10, 11, 13, 15] {
        let d = vec!["0."; n].join(", ");
        let p = write_yaml(
            dir.path(),
            &format!("d{n}.yml"),
            &format!("{K_OK}D: [ {d} ]\n"),
        );
        let e = read_intrinsics(&p).unwrap_err().to_string();
        assert!(e.contains(&format!("{n} coefficients")), "{n}: {e}");
    }
    for n in [4usize, 5, 8, 12, 14] {
        let d = vec!["0."; n].join(", ");
        let p = write_yaml(
            dir.path(),
            &format!("d{n}.yml"),
            &format!("{K_OK}D: [ {d} ]\n"),
        );
        assert_eq!(read_intrinsics(&p).unwrap().distortion.len(), n);
    }
}

#[test]
fn a_camera_matrix_that_is_not_k_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_yaml(
        dir.path(),
        "k22.yml",
        "K: [ 540., 0., 320., 0., 540., 240., 0., 0., 2. ]\nD: [ 0., 0., 0., 0., 0. ]\n",
    );
    let e = read_intrinsics(&p).unwrap_err().to_string();
    assert!(e.contains("k22.yml") && e.contains("0, 0, 1"), "{e}");
}

#[test]
fn the_import_moves_the_principal_point_half_a_pixel() {
    // OpenCV's centred principal point for 640x480 is (319.5, 239.5): relight's image centre.
    let dir = tempfile::tempdir().unwrap();
    let p = write_yaml(
        dir.path(),
        "centred.yml",
        "K: [ 540., 0., 319.5, 0., 540., 239.5, 0., 0., 1. ]\nD: [ 0., 0., 0., 0., 0. ]\n",
    );
    let spec = LensSpec::from_opencv(LensKind::Pinhole, "centred.yml");
    let lens = resolve_lens(&spec, &p).unwrap();
    let axis = lens
        .unproject(DVec2::new(320.0, 240.0))
        .unwrap()
        .normalize();
    assert!(axis.angle_between(DVec3::Z) < 1e-12, "{axis}");
}
