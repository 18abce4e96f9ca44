//! The two-view geometry of `relight calib room` (issue 30, paper §2.1 steps 1–3) on real
//! photographs, not pictures relight made itself.
//!
//! `tests/data/real-boards/`: OpenCV's sample photographs `right*.jpg` (Apache-2.0 / BSD-3-Clause,
//! as Debian's `opencv-doc` 4.6 ships them; see the folder's README) of a hand-held 10×7-square
//! board of 25 mm squares, 640×480 grey, a webcam with strong barrel distortion, clutter around
//! the board. Beside them OpenCV's intrinsics (`cv::calibrateCamera`) and each photo's pose
//! (`findChessboardCorners` + `cornerSubPix` + `solvePnP`): the reference this file measures
//! against, computed by code that is not ours.
//!
//! The camera stood still and the board moved, so in the board's frame two photos are two views
//! of one still board from two camera positions and orientations, as two probe frames are of a
//! room. The clutter moved with the camera: in the board's frame it is no still scene, and
//! points matched on it have no truth (they are counted, not checked).

use glam::{DMat3, DVec3};
use relight::lens::{Lens, LensKind, LensSpec};
use relight::near::stereo::{StereoSettings, View, corners, log_luminance, room_points};
use std::path::{Path, PathBuf};

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/real-boards")
}

fn lens() -> Lens {
    let spec = LensSpec::from_opencv(LensKind::Pinhole, "right_intrinsics.yml");
    relight::calib::resolve_lens(&spec, &data().join("lens.toml")).unwrap()
}

/// A photo as linear RGB (the JPEG's codes through the sRGB curve).
fn linear(name: &str) -> Vec<f32> {
    let rgb = image::open(data().join(name)).unwrap().to_rgb8().into_raw();
    relight::color::decode_srgb8(&rgb)
        .into_iter()
        .flatten()
        .collect()
}

/// OpenCV's pose of a photo: board → camera rotation and translation.
struct Pose {
    r: DMat3,
    t: DVec3,
}

impl Pose {
    fn camera_position(&self) -> DVec3 {
        -(self.r.transpose() * self.t)
    }
    fn view<'a>(&self, frame: &'a [f32], lens: &'a Lens) -> View<'a> {
        View {
            frame,
            lens,
            position: self.camera_position(),
            to_scene: self.r.transpose(),
        }
    }
}

/// Rodrigues' formula.
fn rotation(rvec: DVec3) -> DMat3 {
    let angle = rvec.length();
    if angle < 1e-12 {
        return DMat3::IDENTITY;
    }
    DMat3::from_axis_angle(rvec / angle, angle)
}

/// OpenCV's `solvePnP` poses of the 13 photos (`opencv_poses.json`), read once.
fn opencv_poses() -> &'static serde_json::Value {
    static POSES: std::sync::OnceLock<serde_json::Value> = std::sync::OnceLock::new();
    POSES.get_or_init(|| {
        serde_json::from_slice(&std::fs::read(data().join("opencv_poses.json")).unwrap()).unwrap()
    })
}

fn pose(image: &str) -> Pose {
    let p = opencv_poses()["poses"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["image"] == image)
        .unwrap();
    let v = |k: &str| {
        let a: Vec<f64> = p[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        DVec3::new(a[0], a[1], a[2])
    };
    Pose {
        r: rotation(v("rvec")),
        t: v("tvec"),
    }
}

/// The board's 9×6 inner corners, board frame (m).
fn inner_corners() -> Vec<DVec3> {
    (0..6)
        .flat_map(|j| (0..9).map(move |i| DVec3::new(0.025 * i as f64, 0.025 * j as f64, 0.0)))
        .collect()
}

/// OpenCV's own corners fit its pose and intrinsics to 0.46 px RMS (`right_intrinsics.yml`):
/// the reference is no better than that.
const OPENCV_RMS_PX: f64 = 0.46;

#[test]
fn shi_tomasi_corners_of_a_real_photo_land_on_opencvs_board_corners() {
    // `near::stereo::corners` (the corners `relight calib room` matches) on each photo's
    // log-luminance, against the 54 inner corners OpenCV's pose and intrinsics put in it.
    // Measured: every inner corner found in all 13 photos, the nearest detection a median
    // 0.20-0.38 px away (0.71 px on right02.jpg, the board turned 77° and steep), the worst
    // 0.55-2.12 px. The Shi-Tomasi peaks alone (before the gradient-orthogonality refinement)
    // sat a median 2.6 px off, on the diagonals around each x-junction. Bounds: the median within
    // 2x OpenCV's RMS + 0.1 px, which the unrefined peaks miss 2.5-fold; every corner within
    // 2.5 px, so none is missing (the next detection is half a square, 12 px or more, away).
    let lens = lens();
    let s = StereoSettings::default();
    for k in [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14] {
        let name = &format!("right{k:02}.jpg");
        let p = pose(name);
        let found = corners(&log_luminance(&linear(name)), &lens, &s);
        let mut off: Vec<f64> = inner_corners()
            .iter()
            .filter_map(|&x| lens.project(p.r * x + p.t))
            .map(|want| {
                found
                    .iter()
                    .map(|c| c.at.distance(want))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        assert_eq!(off.len(), 54, "{name}: the board in front of the camera");
        off.sort_by(f64::total_cmp);
        let (median, worst) = (off[off.len() / 2], off[off.len() - 1]);
        eprintln!(
            "{name}: {} corners; OpenCV's board corners' nearest: median {median:.2} px, worst \
             {worst:.2} px",
            found.len(),
        );
        assert!(
            median <= 2.0 * OPENCV_RMS_PX + 0.1,
            "{name}: median {median:.2} px"
        );
        assert!(
            worst <= 2.5,
            "{name}: a board corner {worst:.2} px from any found"
        );
    }
}

/// What two photos' points say of the board.
struct BoardPoints {
    /// Points whose pixel in view A shows the board: their |z| and σ (m), and the distance to
    /// the nearest inner corner (m).
    on_board: Vec<(f64, f64, f64)>,
    /// Points elsewhere (the clutter, which moved with the camera: no truth).
    elsewhere: usize,
}

fn board_points(a: &str, b: &str, lens: &Lens) -> (BoardPoints, relight::near::StereoReport) {
    let (pa, pb) = (pose(a), pose(b));
    let (fa, fb) = (linear(a), linear(b));
    let rep = room_points(
        pa.view(&fa, lens),
        pb.view(&fb, lens),
        &StereoSettings::default(),
    )
    .unwrap();
    let grid = inner_corners();
    let mut out = BoardPoints {
        on_board: Vec::new(),
        elsewhere: 0,
    };
    for q in &rep.points {
        // Where view A's ray meets the board's plane: on the board (its 10x7 squares and a
        // margin of half a square) or not.
        let ray = (pa.r.transpose() * lens.unproject(q.in_a).unwrap()).normalize();
        let c = pa.camera_position();
        let hit = c + ray * (-c.z / ray.z);
        if hit.x > -0.04 && hit.x < 0.24 && hit.y > -0.04 && hit.y < 0.165 {
            let near = grid
                .iter()
                .map(|g| g.distance(q.position))
                .fold(f64::INFINITY, f64::min);
            out.on_board.push((q.position.z.abs(), q.sigma, near));
        } else {
            out.elsewhere += 1;
        }
    }
    (out, rep)
}

#[test]
fn two_real_photos_give_the_boards_plane_within_the_points_uncertainty() {
    // `near::stereo::room_points` as `relight calib room` runs it, on the twelve pairs of photos
    // whose views turn by 13-34° (a probe set down again by hand), with OpenCV's poses as the
    // two views' positions and orientations. Truth: the board's plane z = 0 and its inner
    // corners on a 25 mm grid. Measured: 87-105 points on the board a pair, 94.6-100 % of them
    // within 3σ of its plane (σ: one pixel's depth error, 1.3-4.7 mm median), 43-54 of the 54
    // inner corners triangulated, each a median 0.29-0.75 mm from its place on the grid; the
    // rest are look-alikes (the next corner of the same polarity on the epipolar line) that the
    // ratio, mutual and neighbour tests did not catch. Before B's window was warped through the
    // plane facing A (unrotated 7x7 windows), the six pairs turned by at most 16° gave 39-49
    // inner corners, the others few; without the neighbour test, 89.8 % of right05 + right12's
    // points are within 3σ; before it, with the gap bound at 1 % of the distance instead of
    // 2 px, pairs had points 0.2-1.3 m off the board. Bounds: 90 % within 3σ in every pair (the
    // worst measured 94.6 %); the grid's median within 1 mm (1.3x the worst measured, about 2 px
    // at 0.3 m); at least 70 points and 35 inner corners a pair (a fifth below the fewest
    // measured).
    let pairs = [
        ("right01.jpg", "right04.jpg"),
        ("right05.jpg", "right12.jpg"),
        ("right06.jpg", "right07.jpg"),
        ("right07.jpg", "right08.jpg"),
        ("right08.jpg", "right12.jpg"),
        ("right11.jpg", "right14.jpg"),
        ("right03.jpg", "right04.jpg"),
        ("right05.jpg", "right08.jpg"),
        ("right06.jpg", "right08.jpg"),
        ("right07.jpg", "right12.jpg"),
        ("right01.jpg", "right03.jpg"),
        ("right06.jpg", "right12.jpg"),
    ];
    check_pairs(
        &pairs,
        Bounds {
            within_3_sigma: 0.90,
            points: 70,
            inner_corners: 35,
        },
    );
}

/// What every pair of [`check_pairs`] must give.
struct Bounds {
    /// Fraction of the points on the board within 3σ of its plane.
    within_3_sigma: f64,
    /// Points on the board.
    points: usize,
    /// Inner corners triangulated (each within 5 mm of its place on the grid).
    inner_corners: usize,
}

/// Each pair as two views of the still board through `room_points`, its figures printed, held
/// to `bounds` and to a grid median within 1 mm.
fn check_pairs(pairs: &[(&str, &str)], bounds: Bounds) {
    let lens = lens();
    for &(a, b) in pairs {
        let (pts, rep) = board_points(a, b, &lens);
        let n = pts.on_board.len();
        let within = pts.on_board.iter().filter(|p| p.0 <= 3.0 * p.1).count();
        let mut grid_mm: Vec<f64> = pts
            .on_board
            .iter()
            .filter(|p| p.2 < 0.005)
            .map(|p| 1e3 * p.2)
            .collect();
        grid_mm.sort_by(f64::total_cmp);
        let mut sigma_mm: Vec<f64> = pts.on_board.iter().map(|p| 1e3 * p.1).collect();
        sigma_mm.sort_by(f64::total_cmp);
        eprintln!(
            "{a} + {b}: corners {:?}; {} points: {n} on the board ({within} within 3σ, σ median \
             {:.2} mm), {} elsewhere; {} inner corners, a median {:.2} mm off the grid; refused: \
             {} unmatched, {} ambiguous, {} not mutual, {} uncertain, {} off their neighbours",
            rep.corners,
            rep.points.len(),
            sigma_mm.get(n / 2).copied().unwrap_or(f64::NAN),
            pts.elsewhere,
            grid_mm.len(),
            grid_mm.get(grid_mm.len() / 2).copied().unwrap_or(f64::NAN),
            rep.unmatched,
            rep.ambiguous,
            rep.not_mutual,
            rep.uncertain,
            rep.inconsistent,
        );
        assert!(n >= bounds.points, "{a} + {b}: {n} points on the board");
        assert!(
            within as f64 >= bounds.within_3_sigma * n as f64,
            "{a} + {b}: {within} of {n} within 3σ of the board"
        );
        assert!(
            grid_mm.len() >= bounds.inner_corners,
            "{a} + {b}: {} inner corners",
            grid_mm.len()
        );
        let median = grid_mm[grid_mm.len() / 2];
        assert!(median <= 1.0, "{a} + {b}: the grid's median {median:.2} mm");
    }
}

#[test]
fn real_photos_turned_by_38_to_50_degrees_still_give_the_board() {
    // The same as above on the twelve pairs turned further, 38.6-50.3° (baselines 0.10-0.29 m),
    // where B's warped window sees the board foreshortened and σ falls below a millimetre in
    // most (OpenCV's poses, at 0.46 px RMS, are then no better than the points). Measured:
    // 78-102 points on the board a pair, 82.1-100 % within 3σ (the worst right05 + right07, σ
    // 0.50 mm), 42-54 inner corners, grid medians 0.18-0.52 mm. Bounds: 75 % within 3σ (below
    // the worst measured by a tenth of it: the pose's error is a fraction of σ there), at least
    // 62 points and 34 inner corners (a fifth below the fewest), the grid's median within 1 mm.
    check_pairs(
        &[
            ("right06.jpg", "right13.jpg"),
            ("right05.jpg", "right07.jpg"),
            ("right01.jpg", "right09.jpg"),
            ("right05.jpg", "right06.jpg"),
            ("right04.jpg", "right09.jpg"),
            ("right12.jpg", "right14.jpg"),
            ("right03.jpg", "right09.jpg"),
            ("right11.jpg", "right12.jpg"),
            ("right05.jpg", "right14.jpg"),
            ("right11.jpg", "right13.jpg"),
            ("right05.jpg", "right11.jpg"),
            ("right07.jpg", "right13.jpg"),
        ],
        Bounds {
            within_3_sigma: 0.75,
            points: 62,
            inner_corners: 34,
        },
    );
}
