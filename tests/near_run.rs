//! A room's near sources in a running pipeline (`[near]`, issue 30): the room's mesh from an OBJ
//! file, the synthetic room day, the map in every lighting update (`Method::update`), the frames'
//! cache, `relight run` on the CPU and GPU backends, and what `[near]` refuses.
//!
//! The room is `pipelines/room-near.obj` (written from `relight::eval::near::synthetic_room`, a
//! test below holds them equal), all synthetic: no real room is in `../shared/data`.

mod common;

use glam::DVec3;
use relight::assemble::{RunParts, probe_calib};
use relight::blend::BlendSums;
use relight::config::Pipeline;
use relight::env::Dark;
use relight::eval::accuracy::accuracy;
use relight::eval::near::{PROBE_POSITION, synthetic_room};
use relight::eval::synthetic::SyntheticDay;
use relight::eval::truth::{Quadrature, render_with};
use relight::near::{Patch, Room};
use relight::pipeline::Lighting;
use relight::stream::{ProbeData, ProbeImage};
use std::cell::RefCell;
use std::path::Path;

/// The small shadows scene (160×120) with the shipped room as `[near]`, `model` its model, as if
/// read from `pipelines/` (where the room's OBJ is).
fn small_room(model: &str) -> Pipeline {
    let text = common::in_the_shipped_room(
        common::Fixture::parse(&relight::demo::small_shadows_text()),
        model,
    )
    .text();
    Pipeline::from_str(&text, Path::new("pipelines/room-near-test.toml")).unwrap()
}

#[test]
fn the_shipped_room_is_the_synthetic_room() {
    // pipelines/room-near.obj and .mtl hold relight bench near's room: the same corners and
    // emissions, named per part. The OBJ reader (tobj) parses f32: a corner is within half an
    // f32 ulp of the decimal written (1.2e-7 m at 2.6 m; bound 1e-6 m).
    let room = Room::load(Path::new("pipelines/room-near.obj")).unwrap();
    let want = synthetic_room();
    assert_eq!(room.patches.len(), want.len());
    for (got, want) in room.patches.iter().zip(&want) {
        for (a, b) in got.corners.iter().zip(&want.corners) {
            assert!(a.distance(*b) < 1e-6, "{a} vs {b}");
        }
        let off = (got.radiance - want.radiance).abs() / want.radiance;
        assert!(
            off.max_element() < 1e-6,
            "{} vs {}",
            got.radiance,
            want.radiance
        );
    }
    assert_eq!(room.names[0], "wall-south");
    assert_eq!(room.names[13], "lamp-2");
    // The lamps: the two parts glowing more than 10× the room's mean, two triangles each.
    assert_eq!(
        room.lamps(relight::near::LAMP_FACTOR),
        vec![vec![10, 11], vec![12, 13]]
    );
    // Written back and read again: the same room.
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("copy.obj");
    room.write(&copy).unwrap();
    assert_eq!(Room::load(&copy).unwrap(), room);
}

#[test]
fn a_bad_room_file_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let f = dir.path().join(name);
        std::fs::write(&f, text).unwrap();
        f
    };
    let cases = [
        ("empty.obj", "# nothing\n", "no triangles"),
        (
            "flat.obj",
            "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
            "triangle 1",
        ),
        (
            "nomtl.obj",
            "mtllib missing.mtl\no lamp\nusemtl glow\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "",
        ),
    ];
    for (name, text, says) in cases {
        let f = write(name, text);
        match Room::load(&f) {
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains(name) && e.contains(says), "{name}: {e}");
            }
            // tobj leaves a face whose .mtl is missing without a material: a dark patch.
            Ok(r) => {
                assert_eq!(name, "nomtl.obj", "{name} loaded");
                assert_eq!(r.patches[0].radiance, DVec3::ZERO);
            }
        }
    }
    let neg = write("neg.mtl", "newmtl glow\nKe -1 0 0\n");
    let _ = neg;
    let f = write(
        "neg.obj",
        "mtllib neg.mtl\no lamp\nusemtl glow\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    );
    let e = Room::load(&f).unwrap_err().to_string();
    assert!(e.contains("neg.obj") && e.contains("Ke"), "{e}");
    let missing = Room::load(&dir.path().join("absent.obj"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("absent.obj"), "{missing}");
}

#[test]
fn near_refuses_what_it_does_not_combine_with() {
    // The room's lamps are patches (through the map, or solved from the shadows): not also the
    // sun stage's disks; the message names [near] and the other choice.
    let base = || {
        common::Fixture::parse(&relight::demo::small_shadows_text()).add_toml(
            "near",
            "{ room = \"room-near.obj\", probe-position = [0.35, 0.55, 0.8] }",
        )
    };
    for (fixture, says) in [
        (
            base().add_toml("run.sun", "{ retrace-deg = 0.1, side = 8 }"),
            "[run] sun",
        ),
        (
            base()
                .add_toml("run.light", "{ kind = \"shadows\" }")
                .add_toml("run.sun", "{ retrace-deg = 0.1, side = 8 }"),
            "[run] sun",
        ),
        (base().add_toml("near.samples", "0"), "[near] samples = 0"),
        (
            base().set_toml("near.probe-position", "[0.0, 0.0, nan]"),
            "probe-position",
        ),
    ] {
        let e = Pipeline::from_str(&fixture.text(), Path::new("pipelines/near-refused.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("near-refused.toml") && e.contains(says), "{e}");
    }
    let e = Pipeline::from_str(
        &common::Fixture::parse(&relight::demo::small_shadows_text())
            .add_toml(
                "near",
                "{ room = \"nowhere.obj\", probe-position = [0, 0, 1] }",
            )
            .text(),
        Path::new("pipelines/near-refused.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("nowhere.obj"), "{e}");
}

/// The lighting update of `p` (its bundle `bundle`) of probe frame `frame`, through the run's own
/// parts; `said` gets what the parts say.
fn update(
    p: &Pipeline,
    bundle: &relight::bundle::Bundle,
    frame: &[f32],
    said: &RefCell<Vec<String>>,
) -> Lighting {
    let calib = probe_calib(p).unwrap();
    let mode = p.mode(None).unwrap();
    let parts = RunParts::new(p, bundle, &calib, mode, &|m| {
        said.borrow_mut().push(m.into())
    })
    .unwrap();
    let method = parts.method(false);
    let mut state = method.new_state();
    let mut lighting = Lighting::default();
    let input = ProbeImage {
        data: ProbeData::Linear(frame.to_vec()),
        ..ProbeImage::new(calib.lens.width, calib.lens.height)
    };
    method.update(&input, &mut state, &mut lighting).unwrap();
    lighting
}

#[test]
fn a_run_lights_the_room_through_its_map_as_the_truth_does() {
    // The synthetic room day's first keyframe (lamp 1 at its full emission, lamp 2 at 0.1 of it:
    // `0.55 + 0.45 cos 2π(t − j/n)` at t = 0), its probe frame bracketed and noisy as a rig's,
    // lit by the run's own update (`RunParts`, `Method::update`): `[near] model = "map"` against
    // `"distant"`, scored against the truth renderer lit by the room at those emissions (3
    // levels of sub-triangles; the day's camera frames use 2, the sources' only).
    // Measured: map 1.12 % / 0.57 % (object / shadow ratio; the frames' 8² samples and the
    // probe's bracketed noise set them), distant 57.2 % / 9.07 %: the map's bounds are the
    // issue's 2 % for the object and 2× the measured shadow error, the distant model at least
    // 3× worse in both (the goal).
    let p = small_room("map");
    let distant = small_room("distant");
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "room.bundle");
    let calib = probe_calib(&p).unwrap();
    let room = p.room.clone().unwrap();
    let domain = p.dome.spec().domain;
    let day = SyntheticDay::room(
        (&p.camera, &p.scene),
        domain,
        (&room, PROBE_POSITION),
        &calib,
        16,
        20.0,
    )
    .unwrap();
    let mut frame = vec![0.0; 3 * (calib.lens.width * calib.lens.height) as usize];
    day.probe_at(0.0, &mut frame);
    let lit: Vec<Patch> = room
        .patches
        .iter()
        .enumerate()
        .map(|(i, t)| Patch {
            radiance: t.radiance * if i >= 12 { 0.1 } else { 1.0 },
            ..*t
        })
        .collect();
    let q = Quadrature::new(&Dark, domain, 64)
        .unwrap()
        .with_near(&lit, 3);
    let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
    // The day's frames are in units of the camera's white; the truth in the room's.
    let scaled = |s: &BlendSums| common::scaled_sums(s, day.white);
    let said = RefCell::new(Vec::new());
    let map = update(&p, &bundle, &frame, &said);
    let far = update(&distant, &bundle, &frame, &said);
    let (a, b) = (
        accuracy(&bundle, &scaled(&map.sums), &truth),
        accuracy(&bundle, &scaled(&far.sums), &truth),
    );
    eprintln!(
        "map {:.2} % / {:.2} %, distant {:.2} % / {:.2} % (kept {} / {})",
        100.0 * a.rel_rmse_object,
        100.0 * a.rel_rmse_shadow,
        100.0 * b.rel_rmse_object,
        100.0 * b.rel_rmse_shadow,
        map.kept,
        far.kept
    );
    assert!(a.rel_rmse_object < 0.02, "map object {}", a.rel_rmse_object);
    assert!(
        a.rel_rmse_shadow < 0.0115,
        "map shadow {}",
        a.rel_rmse_shadow
    );
    assert!(b.rel_rmse_object > 3.0 * a.rel_rmse_object);
    assert!(b.rel_rmse_shadow > 3.0 * a.rel_rmse_shadow);
    // The map's update blends the 14 patches beside whatever dome cells pruning keeps.
    assert!(map.kept >= 14, "{} sources", map.kept);
    let said = said.into_inner();
    assert!(
        said.iter().any(|m| m.starts_with("near: 14 patches")),
        "{said:?}"
    );
    assert!(
        said.iter().any(|m| m.contains("taken as distant")),
        "{said:?}"
    );
    // The frames were cached beside the pipeline's bundle: a second run's parts read them, and
    // its update is the same to the bit.
    let again = RefCell::new(Vec::new());
    let second = update(&p, &bundle, &frame, &again);
    assert!(
        again.borrow().iter().any(|m| m.contains("read from")),
        "{:?}",
        again.borrow()
    );
    assert_eq!(second.sums, map.sums);
}

#[test]
fn relight_run_with_near_light_on_the_gpu_equals_the_cpu() {
    // `relight run` of the small room, lossless, on both backends: every frame within one code
    // of the CPU backend's (the patches' light summed on the CPU and added to the GPU's blend),
    // 14 patches blended per update on both.
    let dir = tempfile::tempdir().unwrap();
    for f in ["room-near.obj", "room-near.mtl"] {
        std::fs::copy(Path::new("pipelines").join(f), dir.path().join(f)).unwrap();
    }
    let text = common::in_the_shipped_room(
        common::Fixture::parse(&relight::demo::small_shadows_text()),
        "map",
    )
    .set("run.day_period_s", 600.0)
    .set_toml("run.sink", "{ kind = \"raw-stdout\" }")
    .text();
    common::write(dir.path(), "room.toml", &text);
    let [cpu_r, gpu_r] = common::cpu_and_gpu_runs(dir.path(), "room.toml", 12, (160, 120));
    for r in [&cpu_r, &gpu_r] {
        let kept = r["kept_mean"].as_f64().unwrap();
        assert!(kept >= 14.0, "{kept} sources per update: {r}");
    }
}

#[test]
fn relight_still_lights_a_photo_of_the_room_through_its_map() {
    // `relight still` of one photo of the room (the synthetic room day's first camera keyframe,
    // 8-bit) with the probe frame taken with it (linear EXR): the same RunParts as `relight run`,
    // so the map and the patches' frames light it. Its check of the photo against the probe's
    // light on the unshadowed scene (as `relight run` measures it) measured 1.003 in every channel
    // through the map and 0.511 / 0.545 / 0.565 with `model = "distant"` (its light 1.8–2× too
    // bright). The bounds: every channel within 3 % of 1 through the map (10× what was measured:
    // the photo's 8-bit quantization and the probe's bracket noise), the distant model's below 0.8.
    let dir = tempfile::tempdir().unwrap();
    for f in ["room-near.obj", "room-near.mtl"] {
        std::fs::copy(Path::new("pipelines").join(f), dir.path().join(f)).unwrap();
    }
    let p = small_room("map");
    let calib = probe_calib(&p).unwrap();
    let room = p.room.clone().unwrap();
    let day = SyntheticDay::room(
        (&p.camera, &p.scene),
        p.dome.spec().domain,
        (&room, PROBE_POSITION),
        &calib,
        16,
        20.0,
    )
    .unwrap();
    let (w, h) = p.camera.size();
    let mut photo = vec![0u8; 3 * (w * h) as usize];
    day.camera_at(0.0, &mut photo);
    relight::image_io::write_png_bytes(&dir.path().join("photo.png"), w, h, &photo).unwrap();
    let mut probe = vec![0.0; 3 * (calib.lens.width * calib.lens.height) as usize];
    day.probe_at(0.0, &mut probe);
    let px: Vec<[f32; 3]> = probe.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    relight::image_io::write_exr_layers(
        &dir.path().join("probe.exr"),
        calib.lens.width,
        calib.lens.height,
        &[("rgb", &px)],
    )
    .unwrap();
    let gain = |model: &str| -> [f64; 3] {
        let text = common::Fixture::parse(&relight::demo::small_shadows_text())
            .add_toml(
                "near",
                &format!(
                    "{{ room = \"room-near.obj\", probe-position = [0.35, 0.55, 0.8], model = \
                     \"{model}\" }}"
                ),
            )
            .text();
        common::write(dir.path(), "room.toml", &text);
        let out = assert_cmd::Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir.path())
            .args(["still", "room.toml", "photo.png", "-o", "out.png"])
            .args(["--probe", "probe.exr"])
            .assert()
            .success();
        let said = String::from_utf8_lossy(&out.get_output().stderr).to_string();
        assert!(dir.path().join("out.png").exists(), "{said}");
        let line = said
            .lines()
            .find(|l| l.starts_with("camera gain against the probe's light"))
            .unwrap_or_else(|| panic!("{said}"));
        eprintln!("{model}: {line}");
        let nums: Vec<f64> = line
            .split(['[', ']', ','])
            .filter_map(|t| t.trim().parse().ok())
            .collect();
        [nums[0], nums[1], nums[2]]
    };
    let map = gain("map");
    assert!(map.iter().all(|g| (g - 1.0).abs() < 0.03), "{map:?}");
    let far = gain("distant");
    assert!(far.iter().all(|g| *g < 0.8), "{far:?}");
}

#[test]
fn two_rooms_in_one_scene_keep_their_frames_cached_each() {
    // The shipped room and the same room with its second lamp 10 cm lower, traced in turn for one
    // bundle: each traces once and is read back after the other was traced (a cache keyed by
    // the scene alone held the last room's frames only, and the first room traced again).
    let p = small_room("map");
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "room.bundle");
    let calib = probe_calib(&p).unwrap();
    let shipped = p.room.clone().unwrap();
    let mut lower = shipped.clone();
    for t in &mut lower.patches[12..] {
        for c in &mut t.corners {
            c.z -= 0.1;
        }
    }
    let trace = relight::near::NearTrace {
        camera: &p.camera,
        scene: &p.scene,
        bundle: &bundle,
        scene_hash: bundle.header().scene_hash,
        samples: 4,
    };
    let cache = dir.path().join("room.bundle");
    let from = |room: &Room| {
        relight::near::near_light(
            room,
            Some((&calib, PROBE_POSITION)),
            &trace,
            &cache,
            &|_| {},
        )
        .1
    };
    use relight::near::FramesFrom;
    assert!(matches!(from(&shipped), FramesFrom::Traced(_)));
    assert!(matches!(from(&lower), FramesFrom::Traced(_)));
    let cached = [&shipped, &lower].map(|room| match from(room) {
        FramesFrom::Cache(file) => file,
        other => panic!("traced again: {other:?}"),
    });
    assert_ne!(cached[0], cached[1], "a cache file per room");
    for f in &cached {
        assert!(
            f.extension() == Some("near".as_ref()) && f.starts_with(dir.path()),
            "{}",
            f.display()
        );
    }
    let files = std::fs::read_dir(dir.path())
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension() == Some("near".as_ref()))
        .count();
    assert_eq!(files, 2, "a cache file per room");
}
