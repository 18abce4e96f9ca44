//! The checkerboard found in real photographs (issue 27), not pictures relight made itself.
//!
//! `tests/data/real-boards/`: thirteen 640×480 grey webcam photographs of a hand-held 10×7-square
//! board (25 mm squares) from OpenCV's samples (`samples/data/right*.jpg`, Apache-2.0 /
//! BSD-3-Clause, as Debian's `opencv-doc` 4.6 ships them), with strong barrel distortion and
//! clutter around the board: a monitor showing other boards, a keyboard, a striped shirt, a hand
//! over the board's edge. Beside them the camera's intrinsics from `cv::calibrateCamera` over
//! these images and, for each photo, OpenCV's pose (`findChessboardCorners` + `cornerSubPix` +
//! `solvePnP` with those intrinsics); see the folder's README.

use relight::calib::marker::{Board, find_board, find_pose};
use relight::lens::{LensKind, LensSpec};
use std::path::{Path, PathBuf};

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/real-boards")
}

/// OpenCV's pose of one photo: the camera's distance to the board's centre and its height above
/// the board's plane, metres (neither depends on how the board's axes are named).
struct Reference {
    image: String,
    distance: f64,
    height: f64,
}

fn references() -> Vec<Reference> {
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data().join("opencv_poses.json")).unwrap()).unwrap();
    j["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| Reference {
            image: p["image"].as_str().unwrap().to_string(),
            distance: p["distance_to_board_centre_m"].as_f64().unwrap(),
            height: p["height_above_board_m"].as_f64().unwrap(),
        })
        .collect()
}

fn lens() -> relight::lens::Lens {
    let spec = LensSpec::from_opencv(LensKind::Pinhole, "right_intrinsics.yml");
    relight::calib::resolve_lens(&spec, &data().join("lens.toml")).unwrap()
}

fn photo(name: &str) -> Vec<u8> {
    image::open(data().join(name)).unwrap().to_rgb8().into_raw()
}

/// The bound: the camera's distance to the board's centre and its height within 2 mm of
/// OpenCV's, in at least 12 of the 13 photos.
const MAX_MM: f64 = 2.0;

#[test]
fn the_board_is_found_in_real_photos_where_opencv_finds_it() {
    let found = found_within_bounds(&|rgb| rgb);
    assert!(found >= 12, "{found} of 13 within {MAX_MM} mm");
}

/// The same photos at a third of their contrast (codes `v → 100 + v/3`, as a board in haze or
/// behind glare) and mildly blurred (a Gaussian of σ = 1 pixel, a camera slightly out of focus):
/// the bound again.
#[test]
fn the_board_is_found_at_low_contrast_and_mild_blur() {
    let found = found_within_bounds(&|rgb: Vec<u8>| {
        let img = image::RgbImage::from_raw(640, 480, rgb).unwrap();
        let mut img = image::imageops::blur(&img, 1.0);
        for v in img.iter_mut() {
            *v = 100 + *v / 3;
        }
        img.into_raw()
    });
    assert!(found >= 12, "{found} of 13 within {MAX_MM} mm");
}

/// How many of the photos, each changed by `change`, give a pose within [`MAX_MM`] of OpenCV's;
/// the table on stderr.
fn found_within_bounds(change: &dyn Fn(Vec<u8>) -> Vec<u8>) -> usize {
    let lens = lens();
    let board = Board::parse("checker:10x7", 0.025).unwrap();
    let mut found = 0;
    let mut table = String::from(
        "| photo | corners | RMS px | distance mm (OpenCV) | Δ mm | height mm (OpenCV) | Δ mm |\n|---|---|---|---|---|---|---|\n",
    );
    for r in references() {
        match find_pose(&change(photo(&r.image)), &lens, &board) {
            Ok(p) => {
                let c = p.camera_position();
                let (dd, dh) = (
                    1e3 * (c.length() - r.distance),
                    1e3 * (c.z.abs() - r.height),
                );
                table += &format!(
                    "| {} | {} | {:.3} | {:.1} ({:.1}) | {:+.2} | {:.1} ({:.1}) | {:+.2} |\n",
                    r.image,
                    p.corners,
                    p.rms_px,
                    1e3 * c.length(),
                    1e3 * r.distance,
                    dd,
                    1e3 * c.z.abs(),
                    1e3 * r.height,
                    dh
                );
                // Every inner corner: a pose from a part of the board would pass the distance
                // check by luck at best.
                assert_eq!(
                    p.corners, 54,
                    "{}: every inner corner of a 10x7 board",
                    r.image
                );
                if dd.abs() < MAX_MM && dh.abs() < MAX_MM {
                    found += 1;
                }
            }
            Err(e) => table += &format!("| {} | not found: {e} | | | | | |\n", r.image),
        }
    }
    eprintln!("{table}");
    found
}

/// Two boards in view: `right12.jpg` with a half-size copy of `right03.jpg` laid over the clutter
/// on its right, once whole (a second lattice of the board's count, smaller) and once cut to part
/// of its squares (a lattice of another count). The copy is a real board's picture, though not
/// one this lens took of a flat board at that place. Either way the board that is in view whole
/// and largest is taken, with the pose it has alone, and the other is named.
#[test]
fn with_a_second_board_in_view_the_right_one_is_taken_and_the_other_named() {
    let lens = lens();
    let board = Board::parse("checker:10x7", 0.025).unwrap();
    let alone = find_pose(&photo("right12.jpg"), &lens, &board).unwrap();
    let other = image::open(data().join("right03.jpg")).unwrap().to_rgb8();
    let whole = image::imageops::resize(&other, 320, 240, image::imageops::FilterType::Triangle);
    let part = image::imageops::crop_imm(&whole, 70, 40, 150, 120).to_image();
    for (copy, expect) in [
        (
            whole,
            "9x6 (the board's count too, smaller in view); took the largest in view of the 2",
        ),
        (part, "(another count); took the 9x6 one, the board's count"),
    ] {
        let mut img = image::open(data().join("right12.jpg")).unwrap().to_rgb8();
        image::imageops::overlay(&mut img, &copy, 330, 10);
        let (pose, notes) = find_board(img.as_raw(), &lens, &board).unwrap();
        eprintln!("{notes:?}");
        // The same corners, so the same pose to rounding: a corner taken from the copy would
        // move it by centimetres.
        let moved = (pose.camera_position() - alone.camera_position()).length();
        assert!(
            moved < 1e-6,
            "the pose moved by {moved} m with a second board in view"
        );
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(notes[0].contains(expect), "{notes:?}");
    }
}

/// `relight calib pose PIPELINE DIR` as a user with a still webcam runs it: a pipeline whose
/// camera is this one (its OpenCV intrinsics), a directory of frames of one view (`right03.jpg`
/// as taken, a little blurred, and at lower contrast) and one frame without the board. One
/// pose, OpenCV's within the bound, its spread printed, the empty frame left out by name.
#[test]
fn calib_pose_over_a_directory_of_frames_gives_one_pose_and_its_spread() {
    let dir = tempfile::tempdir().unwrap();
    let demo = relight::demo::DEMO_PIPELINE;
    let (lens_at, pose_at) = (
        demo.find("[camera.lens]").unwrap(),
        demo.find("[camera.pose]").unwrap(),
    );
    let pipeline = dir.path().join("webcam.toml");
    std::fs::write(
        &pipeline,
        format!(
            "{}[camera.lens]\nmodel = \"pinhole\"\nopencv = {:?}\n\n{}",
            &demo[..lens_at],
            data().join("right_intrinsics.yml"),
            &demo[pose_at..]
        ),
    )
    .unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let img = image::open(data().join("right03.jpg")).unwrap().to_rgb8();
    img.save(frames.join("a.png")).unwrap();
    image::imageops::blur(&img, 0.7)
        .save(frames.join("b.png"))
        .unwrap();
    let mut dim = img.clone();
    dim.iter_mut().for_each(|v| *v = 60 + *v / 2);
    dim.save(frames.join("c.png")).unwrap();
    image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]))
        .save(frames.join("d-empty.png"))
        .unwrap();
    let out = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "pose"])
        .arg(&pipeline)
        .arg(&frames)
        .args(["--marker", "checker:10x7", "--size", "0.025"])
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    eprintln!("{stderr}");
    assert!(stderr.contains("the board in 3 of 4 frames"), "{stderr}");
    assert!(
        stderr.contains("left out") && stderr.contains("d-empty.png"),
        "{stderr}"
    );
    assert!(stderr.contains("spread by"), "{stderr}");
    // The mean camera distance, as printed ("..., 0.287 m from its centre"), against OpenCV's
    // 286.7 mm for this photo: 3 decimals of a metre are the print's resolution.
    let r = references()
        .into_iter()
        .find(|r| r.image == "right03.jpg")
        .unwrap();
    let printed: f64 = stderr
        .split(" m from its centre")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no distance in {stderr}"));
    assert!(
        (printed - r.distance).abs() < 0.5e-3 + MAX_MM * 1e-3,
        "{printed} vs {}",
        r.distance
    );
}
