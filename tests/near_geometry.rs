//! A room's geometry from two probe views (issue 30, paper §2.1 steps 1–3): Shi–Tomasi corners in
//! each fisheye frame, matched where their rays meet, triangulated, meshed in view A's image —
//! on the synthetic room with textured walls (`relight::eval::near::textured_room`), rendered by
//! the synthetic probe at two positions. All synthetic: no real room pair is in `../shared/data`.

use glam::DVec3;
use relight::calib::load_probe;
use relight::env::Dark;
use relight::eval::near::{PROBE_POSITION, textured_room};
use relight::eval::synth::render_probe_near;
use relight::near::{
    Patch, RoomPoint, StereoError, StereoSettings, View, mesh_from_points, room_points,
};
use std::path::Path;

/// The probe frame at `at` with multiplicative noise `sigma` (seeded).
fn frame(room: &[Patch], at: DVec3, sigma: f64, seed: u64) -> Vec<f32> {
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    frame_by(&calib, room, at, sigma, seed)
}

/// [`frame`] as the probe `calib` takes it.
fn frame_by(
    calib: &relight::calib::ProbeCalib,
    room: &[Patch],
    at: DVec3,
    sigma: f64,
    seed: u64,
) -> Vec<f32> {
    let mut f = render_probe_near(&Dark, room, calib, at, 2);
    for (k, v) in f.iter_mut().enumerate() {
        let g = relight::rng::gaussian(relight::rng::hash4(seed, k as u64, 7, 0));
        *v *= (1.0 + sigma * g) as f32;
    }
    f
}

/// The room's frames from two probe positions, each through its own calibration (σ 0.4 %), as
/// the linear EXRs a user hands `relight calib room`: `probe-0.exr`, `probe-1.exr` in `dir`.
fn write_probe_frames(
    dir: &Path,
    room: &[Patch],
    views: [(&relight::calib::ProbeCalib, DVec3); 2],
) -> Vec<std::path::PathBuf> {
    let mut files = Vec::new();
    for (k, (calib, at)) in views.into_iter().enumerate() {
        let (w, h) = (calib.lens.width, calib.lens.height);
        let f = frame_by(calib, room, at, 0.004, k as u64 + 1);
        let px: Vec<[f32; 3]> = f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let path = dir.join(format!("probe-{k}.exr"));
        relight::image_io::write_exr_layers(&path, w, h, &[("rgb", &px)]).unwrap();
        files.push(path);
    }
    files
}

/// `relight calib room pipelines/room-near.toml A B --baseline 0.5,0,0 -o OBJ --report REPORT`.
fn calib_room(files: &[std::path::PathBuf], obj: &Path, report: &Path) -> assert_cmd::Command {
    let mut cmd = assert_cmd::Command::cargo_bin("relight").unwrap();
    cmd.args(["calib", "room", "pipelines/room-near.toml"])
        .args([&files[0], &files[1]])
        .args(["--baseline", "0.5,0,0", "-o"])
        .arg(obj)
        .arg("--report")
        .arg(report);
    cmd
}

/// The distance from `p` to the triangle `t` (Ericson, *Real-Time Collision Detection* §5.1.5,
/// by the point's region: a vertex, an edge or the face).
fn distance_to_triangle(p: DVec3, t: &Patch) -> f64 {
    let [a, b, c] = t.corners;
    let on_segment = |u: DVec3, v: DVec3| {
        let d = v - u;
        let s = ((p - u).dot(d) / d.length_squared()).clamp(0.0, 1.0);
        p.distance(u + d * s)
    };
    let n = (b - a).cross(c - a).normalize();
    let q = p - n * (p - a).dot(n);
    // Inside the face: the barycentric signs agree.
    let inside = [(a, b), (b, c), (c, a)]
        .iter()
        .all(|&(u, v)| (v - u).cross(q - u).dot(n) >= 0.0);
    if inside {
        p.distance(q)
    } else {
        on_segment(a, b).min(on_segment(b, c)).min(on_segment(c, a))
    }
}

/// `p`'s distance to the nearest surface of `room`.
fn off_the_room(p: DVec3, room: &[Patch]) -> f64 {
    room.iter()
        .map(|t| distance_to_triangle(p, t))
        .fold(f64::INFINITY, f64::min)
}

/// The points of the textured room from the probe at `PROBE_POSITION` and `step` from there.
fn reconstruct(step: DVec3, sigma: f64) -> (Vec<Patch>, relight::near::StereoReport) {
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let room = textured_room(0.8);
    let (a, b) = (PROBE_POSITION, PROBE_POSITION + step);
    let (fa, fb) = (frame(&room, a, sigma, 1), frame(&room, b, sigma, 2));
    let rep = room_points(
        View {
            frame: &fa,
            lens: &calib.lens,
            position: a,
            to_scene: calib.to_scene,
        },
        View {
            frame: &fb,
            lens: &calib.lens,
            position: b,
            to_scene: calib.to_scene,
        },
        &StereoSettings::default(),
    )
    .unwrap();
    (room, rep)
}

#[test]
fn the_rooms_points_from_two_views_lie_on_the_room_within_their_uncertainty() {
    // The textured room (0.8 m cells, the lamps as in the plain room), the demo's 512² upward
    // fisheye at the bench's position and 0.5 m along +x, 0.4 % noise a pixel. Measured: 58 / 51
    // corners, 47 points kept (8 corners unmatched, 3 off their neighbours' depth), each within
    // 0.37 of its own σ of the room's nearest surface (σ 1–19 cm: one pixel is 0.35° here, and
    // the baseline is an eighth of the farthest distances); the median distance 0.42 cm, the
    // largest 3.6 cm. (Before the corners' gradient-orthogonality refinement: 48
    // points, within 1.27 σ, median 1.5 cm: the Shi–Tomasi peak sits beside the corner.) The
    // bounds: at least 40 points; every point within 2σ + 2 cm of the room; the median within
    // 1 cm (2.5×, and below the unrefined corners' 1.5 cm).
    let (room, rep) = reconstruct(DVec3::new(0.5, 0.0, 0.0), 0.004);
    let mut off: Vec<(f64, &RoomPoint)> = rep
        .points
        .iter()
        .map(|p| (off_the_room(p.position, &room), p))
        .collect();
    off.sort_by(|x, y| x.0.total_cmp(&y.0));
    let worst_in_sigma = off.iter().map(|(d, p)| d / p.sigma).fold(0.0, f64::max);
    let median = off[off.len() / 2].0;
    eprintln!(
        "corners {:?}, points {}, unmatched {}, ambiguous {}, not mutual {}, uncertain {}, \
         inconsistent {}; off the room: median {:.4} m, max {:.4} m, worst {:.2} σ",
        rep.corners,
        rep.points.len(),
        rep.unmatched,
        rep.ambiguous,
        rep.not_mutual,
        rep.uncertain,
        rep.inconsistent,
        median,
        off.last().unwrap().0,
        worst_in_sigma
    );
    assert!(rep.points.len() >= 40, "{} points", rep.points.len());
    for (d, p) in &off {
        assert!(
            *d <= 2.0 * p.sigma + 0.02,
            "{} is {d:.3} m off the room (σ {:.3})",
            p.position,
            p.sigma
        );
    }
    assert!(median < 0.01, "median {median}");
    // The lamps' corners are the best determined (0.9 m away, σ 1.0–1.4 cm): measured within
    // 1.3 cm of the lamp; bound 2 cm.
    let near: Vec<&(f64, &RoomPoint)> = off
        .iter()
        .filter(|(_, p)| p.position.distance(PROBE_POSITION) < 1.2)
        .collect();
    assert!(!near.is_empty(), "no lamp corner");
    assert!(near.iter().all(|(d, _)| *d < 0.02), "{near:?}");
}

#[test]
fn the_rooms_mesh_lies_on_the_room_and_one_view_is_refused() {
    // The mesh over the points (Delaunay in view A's image, no triangle across a depth step or
    // longer than 1.5 m). Measured: 25 triangles, 20 of them with centroids within 3.6 cm of the
    // room, five 0.26–0.28 m off: they span an edge where two surfaces meet (a wall and the
    // ceiling) and cut it, which three corners cannot tell from a slanted plane (a plane fit
    // does not either: each wall holds one row of corners and its ceiling edge, and a
    // horizontal plane through every wall's row explains them as well). With the corners
    // refined, more points sit on those edges than before (18 triangles, two cut). The bounds:
    // at least 10 triangles, four in five within 10 cm (met exactly at 20 of 25: one more
    // triangle across an edge fails it), none beyond 0.6 m (2× the cut measured).
    let (room, rep) = reconstruct(DVec3::new(0.5, 0.0, 0.0), 0.004);
    let mesh = mesh_from_points(&rep.points, PROBE_POSITION, &StereoSettings::default());
    let mut off: Vec<f64> = mesh
        .iter()
        .map(|t| off_the_room(t.centroid(), &room))
        .collect();
    off.sort_by(f64::total_cmp);
    let close = off.iter().filter(|d| **d < 0.10).count();
    eprintln!(
        "mesh: {} triangles, {close} with centroids within 10 cm of the room, the worst {:.3} m off",
        mesh.len(),
        off.last().unwrap()
    );
    assert!(mesh.len() >= 10, "{} triangles", mesh.len());
    assert!(5 * close >= 4 * mesh.len(), "{off:?}");
    assert!(*off.last().unwrap() < 0.6, "{off:?}");
    // The probe did not move: no depth, said so.
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let f = frame(&room, PROBE_POSITION, 0.0, 1);
    let v = View {
        frame: &f,
        lens: &calib.lens,
        position: PROBE_POSITION,
        to_scene: calib.to_scene,
    };
    let e = room_points(v, v, &StereoSettings::default()).unwrap_err();
    assert!(matches!(e, StereoError::NoBaseline(_)), "{e}");
    assert!(e.to_string().contains("baseline"), "{e}");
}

#[test]
fn relight_calib_room_writes_the_mesh_for_near() {
    // The two textured-room frames as a user would have them (linear EXR), through `relight
    // calib room`: the OBJ it writes loads as a `[near] room` with the triangles and points its
    // report counts (the first view's position from pipelines/room-near.toml's `[near]`).
    let dir = tempfile::tempdir().unwrap();
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let room = textured_room(0.8);
    let files = write_probe_frames(
        dir.path(),
        &room,
        [
            (&calib, PROBE_POSITION),
            (&calib, PROBE_POSITION + DVec3::new(0.5, 0.0, 0.0)),
        ],
    );
    let obj = dir.path().join("room.obj");
    let report = dir.path().join("room.json");
    let out = calib_room(&files, &obj, &report).assert().success();
    let said = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(
        said.contains("points") && said.contains("triangles"),
        "{said}"
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let loaded = relight::near::Room::load(&obj).unwrap();
    assert_eq!(
        loaded.patches.len() as u64,
        r["triangles"].as_u64().unwrap()
    );
    assert!(r["points"].as_u64().unwrap() >= 40, "{r}");
    // No baseline: refused by name, nothing written.
    let again = dir.path().join("none.obj");
    let e = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "room", "pipelines/room-near.toml"])
        .args([&files[0], &files[0]])
        .args(["--baseline", "0,0,0", "-o"])
        .arg(&again)
        .assert()
        .failure();
    let msg = String::from_utf8_lossy(&e.get_output().stderr).to_string();
    assert!(msg.contains("baseline"), "{msg}");
    assert!(!again.exists());
}

#[test]
fn a_room_reconstructed_from_two_views_lights_the_scene_better_than_the_distant_probe() {
    // `relight bench near --quick --offsets 0 --room textured --reconstruct 0.5 --second-view 0
    // --truth-levels 2`: the small shadows scene in the textured room, no geometry given: the
    // corners' mesh and the lamps located from their blobs, through the map, the rest of the
    // probe frame on the dome. Measured: map-reconstructed 5.97 % / 1.25 % (object / shadow
    // ratio; 5.96 % / 1.02 % before the corners were refined and the look-alikes refused)
    // against distant 49.3 % / 9.54 % and the map of the given room 0.19 % / 0.15 %. The
    // bounds: the reconstructed map within 2× of 5.96 % / 1.02 %, and at least 3× better than
    // the distant model in both (the goal; 8× / 8× measured).
    let p = relight::config::Pipeline::from_str(
        &relight::demo::small_shadows_text(),
        Path::new("tests/near-geometry.toml"),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let bundle = relight::cache::cached(&p, &dir.path().join("g.bundle"), &|_| {})
        .unwrap()
        .0;
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let room = textured_room(0.8);
    let rows = relight::eval::near::measure(
        &p,
        &bundle,
        &calib,
        (&room, PROBE_POSITION),
        DVec3::ZERO,
        relight::eval::near::NearSampling {
            side: 8,
            truth_levels: 2,
            two_views: None,
            reconstruct: Some(DVec3::new(0.5, 0.0, 0.0)),
        },
        &|_| {},
    );
    let row = |m: &str| rows.iter().find(|r| r.model == m).unwrap();
    let (far, got) = (row("distant"), row("map-reconstructed"));
    for r in &rows {
        eprintln!(
            "{}: {:.2} % / {:.2} %",
            r.model,
            100.0 * r.rel_rmse_object,
            100.0 * r.rel_rmse_shadow
        );
    }
    assert!(got.rel_rmse_object < 0.12, "{got:?}");
    assert!(got.rel_rmse_shadow < 0.021, "{got:?}");
    assert!(far.rel_rmse_object > 3.0 * got.rel_rmse_object);
    assert!(far.rel_rmse_shadow > 3.0 * got.rel_rmse_shadow);
}

#[test]
fn a_second_probe_turned_about_the_vertical_is_given_its_own_calibration() {
    // The second frame from a probe turned 40° about the vertical (its `[orientation]
    // image_up`), through `relight calib room --calib-b`: the views are matched through their
    // own orientations, and the points lie on the room as with one probe (the first test: 47
    // points, within 0.37 σ). Without `--calib-b` the second frame's rays are 40° off: its
    // corners' rays meet A's nowhere near the room. Measured: 46 points, every one within 2σ +
    // 2 cm of the room, with `--calib-b`; none without (the command refuses: too few points for a
    // mesh). Bounds: at least 40 points, all on the room, as the first test's; without, fewer
    // than 10.
    let dir = tempfile::tempdir().unwrap();
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let turned_text = std::fs::read_to_string("calib/demo-probe.toml")
        .unwrap()
        .replace(
            "image_up = [0.0, 1.0, 0.0]",
            &format!(
                "image_up = [{}, {}, 0.0]",
                40f64.to_radians().sin(),
                40f64.to_radians().cos()
            ),
        );
    let turned_path = dir.path().join("turned-probe.toml");
    std::fs::write(&turned_path, &turned_text).unwrap();
    let turned = load_probe(&turned_path).unwrap();
    assert!(
        !turned.to_scene.abs_diff_eq(calib.to_scene, 0.1),
        "the second probe is turned"
    );
    let room = textured_room(0.8);
    let files = write_probe_frames(
        dir.path(),
        &room,
        [
            (&calib, PROBE_POSITION),
            (&turned, PROBE_POSITION + DVec3::new(0.5, 0.0, 0.0)),
        ],
    );
    let points = |second: Option<&Path>| {
        let report = dir.path().join("room.json");
        let mut cmd = calib_room(&files, &dir.path().join("room.obj"), &report);
        if let Some(c) = second {
            cmd.arg("--calib-b").arg(c);
        }
        let ok = cmd.output().unwrap().status.success();
        if !ok {
            return Vec::new();
        }
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        r["point_list"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                let x: Vec<f64> = p[0]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                (DVec3::new(x[0], x[1], x[2]), p[1].as_f64().unwrap())
            })
            .collect::<Vec<_>>()
    };
    let given = points(Some(&turned_path));
    let assumed = points(None);
    let on_room = |pts: &[(DVec3, f64)]| {
        pts.iter()
            .filter(|(x, sigma)| off_the_room(*x, &room) <= 2.0 * sigma + 0.02)
            .count()
    };
    eprintln!(
        "with --calib-b: {} points, {} on the room; without: {} points, {} on the room",
        given.len(),
        on_room(&given),
        assumed.len(),
        on_room(&assumed)
    );
    assert!(given.len() >= 40, "{} points", given.len());
    assert_eq!(on_room(&given), given.len());
    assert!(on_room(&assumed) < 10, "{assumed:?}");
}
