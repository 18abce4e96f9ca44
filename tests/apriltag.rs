//! AprilTag boards (issue 27): `--marker apriltag:36h11:COLSxROWS`, detected by kornia-apriltag,
//! laid out and posed by relight. The board as `relight calib board` draws it decodes to its own
//! ids with each corner where the layout puts it; rendered by the truth renderer on the floor
//! among clutter, at the demo camera's distance, with noise and blur, the pose is the one it was
//! rendered from.

use relight::calib::marker::Marker;
use relight::calib::marker::apriltag::{TagBoard, find_tags};
use relight::eval::pose::{PoseCase, render_texture};
use relight::lens::{LensKind, LensSpec};

/// A pinhole lens of `w × h` pixels without distortion, centred.
fn flat_lens(w: u32, h: u32) -> relight::lens::Lens {
    LensSpec {
        model: LensKind::Pinhole,
        opencv: None,
        width: w,
        height: h,
        fx: 500.0,
        fy: 500.0,
        cx: f64::from(w) / 2.0,
        cy: f64::from(h) / 2.0,
        distortion: vec![],
        fov_deg: None,
    }
    .build()
    .unwrap()
}

#[test]
fn the_printed_board_decodes_to_its_ids_with_each_corner_where_the_layout_puts_it() {
    let board = TagBoard::parse("apriltag:36h11:3x2", 0.04).unwrap();
    let px = 12; // pixels a tag cell
    let img = board.image(px).unwrap();
    let (w, h) = img.dimensions();
    let lens = flat_lens(w, h);
    let found = find_tags(img.as_raw(), &lens, &board).unwrap();
    assert_eq!(
        found.image.len(),
        4 * 6,
        "every corner of the 6 tags: {:?}",
        found.notes
    );
    // Board metres → the image's pixels (its top row the highest y).
    let [bw, bh] = board.image_size();
    let to_px = |b: glam::DVec2| {
        glam::DVec2::new(
            (b.x + 0.5 * bw) / bw * f64::from(w),
            (0.5 * bh - b.y) / bh * f64::from(h),
        )
    };
    let worst = found
        .image
        .iter()
        .zip(&found.board)
        .map(|(p, b)| (*p - to_px(*b)).length())
        .fold(0.0, f64::max);
    // Measured: 0.00 px on the printed image (its corners fall on pixel edges); a corner given
    // to another tag's point, or turned a quarter, is 48 pixels (a tag) off.
    assert!(worst < 0.5, "{worst} px");
    // A board named with fewer tags takes its own and names the rest.
    let smaller = TagBoard::parse("apriltag:36h11:2x2", 0.04).unwrap();
    let found = find_tags(img.as_raw(), &lens, &smaller).unwrap();
    assert_eq!(found.image.len(), 4 * 4);
    let notes = found.notes.join("; ");
    assert!(notes.contains("4 of the board's 4 tags"), "{notes}");
    assert!(
        notes.contains("not of the board left out: ids [4, 5]"),
        "{notes}"
    );
    // Bad markers are refused by name.
    for (m, why) in [
        ("apriltag:25h9", "not supported"),
        ("apriltag:36h11:0x3", "1..=24"),
        ("apriltag:36h11:3", "COLSxROWS"),
        ("tags:36h11", "expected checker"),
    ] {
        let e = Marker::parse(m, 0.04).unwrap_err();
        assert!(e.contains(why), "{m}: {e}");
    }
}

/// The board among clutter: black bars, a checkerboard patch, a ring of dots, on a texture twice
/// the board's size.
fn cluttered(board: &TagBoard, px: u32) -> (image::RgbImage, [f64; 2]) {
    let tags = board.image(px).unwrap();
    let (tw, th) = tags.dimensions();
    let (w, h) = (2 * tw, 2 * th);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([200, 196, 190]));
    for k in 0..12u32 {
        // Bars around the edge, of varied size and angle (axis-aligned here, shifted rows).
        let (x0, y0) = (
            (k * 97) % (w - 60),
            if k % 2 == 0 {
                10 + k * 7
            } else {
                h - 60 - k * 5
            },
        );
        for y in y0..(y0 + 20 + k % 3 * 10).min(h) {
            for x in x0..(x0 + 40 + k % 4 * 15).min(w) {
                img.put_pixel(x, y, image::Rgb([25, 25, 25]));
            }
        }
    }
    for y in 0..h {
        for x in 0..w / 6 {
            if (x / 16 + y / 16) % 2 == 0 && y > h / 3 && y < 2 * h / 3 {
                img.put_pixel(x, y, image::Rgb([30, 30, 30]));
            }
        }
    }
    image::imageops::overlay(&mut img, &tags, i64::from(tw / 2), i64::from(th / 2));
    let [bw, bh] = board.image_size();
    (img, [2.0 * bw, 2.0 * bh])
}

#[test]
fn a_tag_board_among_clutter_gives_the_pose_it_was_rendered_from() {
    let dir = tempfile::tempdir().unwrap();
    let board = TagBoard::parse("apriltag:36h11:6x4", 0.1).unwrap();
    let (texture, size) = cluttered(&board, 16);
    let path = dir.path().join("tags.png");
    texture.save(&path).unwrap();
    // (blur, tags at least, degrees, millimetres). Sharp, with the stated sensor's noise:
    // measured 23 of 24 tags (the farthest corner's lost), 0.035° and 1.08 mm: the bounds are
    // the checkerboard's synthetic test's (tests/calib_pose.rs, 0.2° and 3 mm). Blurred by 0.7
    // pixel: measured 10 tags (the far rows' 4-pixel cells no longer decode), 0.24° and 3.98 mm:
    // bounds of about 2x. A tag given the wrong corners turns the pose by 90° or more.
    for (blur_px, min_tags, max_deg, max_mm) in [(0.0, 20, 0.2, 3.0), (0.7, 8, 0.5, 8.0)] {
        let case = PoseCase {
            square: 0.1,
            distance: 1.0,
            noise: 1.0,
            blur_px,
        };
        let (rgb, camera) = render_texture(&path, size, &case, dir.path());
        let marker = Marker::Tags(board);
        let (pose, notes) = marker.find(&rgb, &camera.lens).unwrap();
        let d = pose.rotation * camera.to_scene;
        let deg = ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        let mm = 1000.0 * (pose.camera_position() - camera.position).length();
        eprintln!(
            "blur {blur_px}: {notes:?}: {deg:.4} deg, {mm:.2} mm, RMS {:.3} px",
            pose.rms_px
        );
        assert!(pose.corners >= 4 * min_tags, "{notes:?}");
        assert!(deg < max_deg && mm < max_mm, "{deg} deg, {mm} mm");
    }
}

/// `relight calib board --marker apriltag:36h11:6x4 -o tags.png`: a board that decodes whole.
#[test]
fn calib_board_draws_a_tag_board_that_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tags.png");
    let run = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .args([
            "calib",
            "board",
            "--marker",
            "apriltag:36h11:6x4",
            "--pixels",
            "10",
            "-o",
        ])
        .arg(&out)
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(stderr.contains("6x4 board of 36h11 tags"), "{stderr}");
    let img = image::open(&out).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    let board = TagBoard::parse("apriltag:36h11:6x4", 0.05).unwrap();
    let found = find_tags(img.as_raw(), &flat_lens(w, h), &board).unwrap();
    assert_eq!(found.image.len(), 4 * 24, "{:?}", found.notes);
}
