//! `relight calib pose` (issue 15): the camera's pose from a checkerboard on the ground, on frames
//! the truth renderer draws with the board as a texture (supersampled, blurred, with the stated
//! sensor's noise), against the pose they were rendered from.

use assert_cmd::Command;
use relight::calib::marker::Board;
use relight::eval::pose::{PoseCase, recover, render_case};

/// The issue's bounds: 0.2° and 3 mm at 640×480, with noise and blur.
const MAX_DEG: f64 = 0.2;
const MAX_MM: f64 = 3.0;

#[test]
fn the_pose_is_recovered_within_the_issues_bounds() {
    let dir = tempfile::tempdir().unwrap();
    // Measured 0.014° / 0.84 mm (8 cm squares at the demo's 2.45 m, the sensor's noise and a
    // 1-pixel blur) and 0.022° / 0.66 mm (5 cm squares at 1.5 m, 4× the noise): bounds of 9× and
    // 3.5× the worse of each. A pose off by a mirror or a turn of the board is off by metres.
    for case in [
        PoseCase {
            square: 0.08,
            distance: 2.45,
            noise: 1.0,
            blur_px: 1.0,
        },
        PoseCase {
            square: 0.05,
            distance: 1.5,
            noise: 4.0,
            blur_px: 0.0,
        },
    ] {
        let row = recover(&case, dir.path());
        eprintln!("{row:?}");
        assert!(row.error.is_none(), "{row:?}");
        assert_eq!(row.corners, 40, "every inner corner of a 9x6 board");
        assert!(row.rotation_error_deg < MAX_DEG, "{row:?}");
        assert!(row.position_error_mm < MAX_MM, "{row:?}");
        // The fit's own residual is what a subpixel corner finder leaves (measured 0.05–0.06).
        assert!(row.rms_px < 0.2, "{row:?}");
    }
}

/// As a user runs it: the frame as a PNG, the pipeline whose lens took it, `-o` a pipeline with
/// the recovered `[camera.pose]` whose camera is the true one; no board, or the wrong board, is
/// refused with what was seen.
#[test]
fn calib_pose_writes_the_pipeline_and_refuses_what_it_cannot_see() {
    let dir = tempfile::tempdir().unwrap();
    let case = PoseCase {
        square: 0.08,
        distance: 2.45,
        noise: 1.0,
        blur_px: 0.0,
    };
    let (rgb, truth) = render_case(&case, dir.path());
    let frame = dir.path().join("frame.png");
    relight::image_io::write_png_bytes(&frame, 640, 480, &rgb).unwrap();
    let pipeline = dir.path().join("demo.toml");
    std::fs::write(&pipeline, relight::demo::DEMO_PIPELINE).unwrap();
    let posed = dir.path().join("posed.toml");
    let out = Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "pose"])
        .arg(&pipeline)
        .arg(&frame)
        .args(["--marker", "checker:9x6", "--size", "0.08", "-o"])
        .arg(&posed)
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    assert!(
        stdout.contains("[camera.pose]") && stdout.contains("rotation"),
        "{stdout}"
    );
    let p = relight::config::Pipeline::load(&posed).unwrap();
    let mm = 1000.0 * (p.camera.position - truth.position).length();
    let d = p.camera.to_scene.transpose() * truth.to_scene;
    let deg = ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    assert!(mm < MAX_MM && deg < MAX_DEG, "{mm} mm, {deg}°");
    // The rest of the file is kept: the same scene.
    assert_eq!(
        p.file.scene,
        relight::config::Pipeline::load(&pipeline)
            .unwrap()
            .file
            .scene
    );
    // A file that takes its camera from the one it extends gets a pose of its own, which
    // replaces the base's look-at pose whole.
    let ext = dir.path().join("ext.toml");
    std::fs::write(&ext, "extends = \"demo.toml\"\n").unwrap();
    Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "pose"])
        .arg(&ext)
        .arg(&frame)
        .args(["--marker", "checker:9x6", "--size", "0.08", "-o"])
        .arg(dir.path().join("ext-posed.toml"))
        .assert()
        .success();
    let e = relight::config::Pipeline::load(&dir.path().join("ext-posed.toml")).unwrap();
    assert!((e.camera.position - p.camera.position).length() < 1e-5);

    // A frame without the board.
    let grey = dir.path().join("grey.png");
    relight::image_io::write_png_bytes(&grey, 640, 480, &vec![128u8; 640 * 480 * 3]).unwrap();
    let err = Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "pose"])
        .arg(&pipeline)
        .arg(&grey)
        .args(["--marker", "checker:9x6", "--size", "0.08"])
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(
        stderr.contains("grey.png") && stderr.contains("found 0 checkerboard corners"),
        "{stderr}"
    );
    // The wrong board: 40 corners in an 8x5 lattice (either way round) are not a 7x6 board's 6x5.
    let err = Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "pose"])
        .arg(&pipeline)
        .arg(&frame)
        .args(["--marker", "checker:7x6", "--size", "0.08"])
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(
        (stderr.contains("8x5 lattice") || stderr.contains("5x8 lattice"))
            && stderr.contains("6x5 inner corners"),
        "{stderr}"
    );
    // A board that looks the same turned.
    let e = Board::parse("checker:8x6", 0.05).unwrap_err();
    assert!(e.contains("180°"), "{e}");
}
