//! Bad input gets an error that names the file and what is wrong: never a panic, never an
//! out-of-bounds read.

mod common;

use common::Fixture;

use relight::bake::bake;
use relight::bundle::{Bundle, HEADER_BYTES};
use relight::config::Pipeline;
use std::path::{Path, PathBuf};

/// A small valid bundle (dome of 25 cells, 80×60: the fuzzer's seed scene) to damage.
fn small_bundle(dir: &Path) -> PathBuf {
    let p = Pipeline::from_str(
        &relight::fuzz::tiny_pipeline_text(),
        Path::new("small.toml"),
    )
    .unwrap();
    let path = dir.join("good.bundle");
    relight::cache::bake_to(&p, &path, &|_| {}).unwrap();
    path
}

fn open_err(path: &Path) -> String {
    Bundle::open(path).expect_err("must be refused").to_string()
}

#[test]
fn damaged_bundles_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let good = small_bundle(dir.path());
    let bytes = std::fs::read(&good).unwrap();
    assert!(Bundle::open(&good).is_ok());
    let put = |name: &str, b: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, b).unwrap();
        p
    };

    // Truncated anywhere: in the header, in the planes, by one byte.
    for cut in [
        0,
        10,
        HEADER_BYTES - 1,
        HEADER_BYTES + 5,
        bytes.len() / 2,
        bytes.len() - 1,
    ] {
        let p = put("cut.bundle", &bytes[..cut]);
        let e = open_err(&p);
        assert!(
            e.contains("cut.bundle") && (e.contains("truncated") || e.contains("bytes")),
            "cut {cut}: {e}"
        );
    }
    // One byte flipped in the payload, in the metadata, in the header.
    for at in [bytes.len() - 3, HEADER_BYTES + 2, bytes.len() / 3, 20] {
        let mut b = bytes.clone();
        b[at] ^= 0x40;
        let p = put("flip.bundle", &b);
        let e = open_err(&p);
        assert!(
            e.contains("flip.bundle") && e.contains("checksum"),
            "byte {at}: {e}"
        );
    }
    // A newer format version.
    let mut b = bytes.clone();
    b[8] = 9;
    let e = open_err(&put("v9.bundle", &b));
    assert!(
        e.contains("v9.bundle") && e.contains("version 9") && e.contains("version 1"),
        "{e}"
    );
    // Not a bundle at all.
    let e = open_err(&put("not.bundle", b"P6\n80 60\n255\n0000000000000000"));
    assert!(e.contains("not a relight bundle"), "{e}");
    let e = open_err(&put("empty.bundle", b""));
    assert!(e.contains("empty.bundle"), "{e}");
    // Missing file.
    let e = open_err(&dir.path().join("absent.bundle"));
    assert!(e.contains("absent.bundle"), "{e}");
}

fn pipeline_err(dir: &Path, text: &str) -> String {
    let p = common::write(dir, "bad.toml", text);
    let err = match Pipeline::load(&p) {
        Err(e) => e.to_string(),
        Ok(p) => bake(&p.camera, &p.scene, &p.dome, &p.file.bake, &|_| {})
            .expect_err("must fail")
            .to_string(),
    };
    assert!(err.contains("bad.toml") || err.contains("camera"), "{err}");
    err
}

#[test]
fn bad_pipelines_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let base = Fixture::small_demo();
    // An unknown key names the key.
    let e = pipeline_err(dir.path(), &base.clone().add("bake.strato", 3).text());
    assert!(e.contains("strato"), "{e}");
    // A mesh with NaN vertices.
    let nan = common::write(
        dir.path(),
        "nan.obj",
        "v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n",
    );
    let with_mesh = |file: &Path| {
        base.clone()
            .set_toml(
                "scene.object.ball.shape",
                &format!("{{ obj = {{ path = {:?} }} }}", file.display().to_string()),
            )
            .text()
    };
    let e = pipeline_err(dir.path(), &with_mesh(&nan));
    assert!(e.contains("ball") && e.contains("not finite"), "{e}");
    // A mesh with no faces.
    let empty = common::write(dir.path(), "empty.obj", "v 0 0 0\nv 1 0 0\n");
    let e = pipeline_err(dir.path(), &with_mesh(&empty));
    assert!(e.contains("ball") && e.contains("no faces"), "{e}");
    // A missing mesh file.
    let e = pipeline_err(dir.path(), &with_mesh(&dir.path().join("nowhere.obj")));
    assert!(e.contains("nowhere.obj"), "{e}");
    // A camera that does not see the object.
    let e = pipeline_err(
        dir.path(),
        &base
            .clone()
            .set_toml("camera.pose.look_at", "[0.35, -5.0, 1.35]")
            .text(),
    );
    assert!(e.contains("does not see the virtual object"), "{e}");
    // Degenerate pose, bad distortion, bad albedo, zero cells.
    let e = pipeline_err(
        dir.path(),
        &base
            .clone()
            .set_toml("camera.pose.look_at", "[0.35, -2.05, 1.35]")
            .text(),
    );
    assert!(e.contains("look_at"), "{e}");
    let e = pipeline_err(
        dir.path(),
        &base
            .clone()
            .set_toml("camera.lens.distortion", "[-0.06, 0.012, 0.0005]")
            .text(),
    );
    assert!(e.contains("distortion") && e.contains("got 3"), "{e}");
    let e = pipeline_err(
        dir.path(),
        &base
            .clone()
            .set_toml("scene.object.ball.material.albedo", "[1.5, 0.78, 0.74]")
            .text(),
    );
    assert!(e.contains("ball") && e.contains("1.5"), "{e}");
    let e = pipeline_err(dir.path(), &base.clone().set("dome.cells", 0).text());
    assert!(
        e.contains("[dome] cells = 0") && e.contains("1..=131072"),
        "{e}"
    );
    // fine_where without a fine level, a region out of range, and a misspelt region key.
    let bake_err = |text: &str| {
        let p = Pipeline::from_str(text, Path::new("tests/bad.toml")).unwrap();
        bake(&p.camera, &p.scene, &p.dome, &p.file.bake, &|_| {})
            .expect_err("must fail")
            .to_string()
    };
    let region = base.clone().add_toml(
        "bake.fine_where",
        "[{ toward = { direction = [0.0, 0.0, 1.0], within-deg = 400.0 } }]",
    );
    let e = bake_err(&region.text());
    assert!(e.contains("fine_split"), "{e}");
    let e = bake_err(&region.add("bake.fine_split", 2).text());
    assert!(e.contains("within-deg 400"), "{e}");
    let e = pipeline_err(
        dir.path(),
        &base
            .add("bake.fine_split", 2)
            .add_toml(
                "bake.fine_where",
                "[{ toward = { direction = [0.0, 0.0, 1.0], within = 4.0 } }]",
            )
            .text(),
    );
    assert!(e.contains("within"), "{e}");
    // A missing pipeline file.
    let e = Pipeline::load(&dir.path().join("none.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.toml"), "{e}");
}

#[test]
fn the_embedded_demo_pipeline_is_valid() {
    let p = Pipeline::demo().expect("demo pipeline");
    assert_eq!(p.camera.size(), (640, 480));
    assert_eq!(p.dome.len(), 400);
    assert_eq!(
        p.file,
        Pipeline::load(Path::new("pipelines/demo.toml"))
            .unwrap()
            .file
    );
}

/// Every pipeline file shipped in `pipelines/` loads, and the variants of the demo share its scene
/// (and so its cached bundle) while changing what they say they change.
#[test]
fn every_shipped_pipeline_loads() {
    let demo = Pipeline::load(Path::new("pipelines/demo.toml")).unwrap();
    let mut names = Vec::new();
    for entry in std::fs::read_dir("pipelines").unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let p = Pipeline::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            names.push(path.file_stem().unwrap().to_string_lossy().to_string());
            if path.ends_with("demo-temporal.toml") {
                assert_eq!(p.scene_hash(), demo.scene_hash());
                assert!(p.file.run.temporal.is_some());
            }
            if path.ends_with("demo-sun.toml") {
                assert_eq!(p.scene_hash(), demo.scene_hash());
                assert!(p.file.run.sun.is_some() && p.file.run.day_period_s == 600.0);
            }
            if path.ends_with("room-distant.toml") {
                let near = Pipeline::load(Path::new("pipelines/room-near.toml")).unwrap();
                assert_eq!(p.scene_hash(), near.scene_hash());
                assert_eq!(p.room, near.room);
                let model = |p: &Pipeline| p.file.near.as_ref().map(|n| n.model);
                assert_eq!(model(&near), Some(relight::near::NearModel::Map));
                assert_eq!(model(&p), Some(relight::near::NearModel::Distant));
            }
            if path.ends_with("demo-4k.toml") {
                // Fewer keyframes of the day than the demo's, so that a 4K run starts sooner.
                assert_eq!(p.camera.size(), (3840, 2160));
                assert_eq!(
                    (p.file.run.day_keyframes, demo.file.run.day_keyframes),
                    (4, relight::pipeline::DAY_KEYFRAMES)
                );
            }
            if path.ends_with("demo-adaptive-sun.toml") {
                let adaptive = Pipeline::load(Path::new("pipelines/demo-adaptive.toml")).unwrap();
                assert_eq!(p.scene_hash(), adaptive.scene_hash());
                assert!(p.file.run.sun.is_some());
            }
        }
    }
    names.sort();
    assert!(
        names.len() >= 5 && names.contains(&"demo-temporal".to_string()),
        "{names:?}"
    );
}

/// The reduced scenes the tests and `bench trade --quick` use are text edits of the demo: each
/// edit must have taken (a demo file whose line changed would leave the 640×480 scene in place).
#[test]
fn the_reduced_demo_scenes_are_what_they_say() {
    use relight::lens::LensModel;
    let small = Pipeline::from_str(
        &relight::demo::small_demo_text(),
        Path::new("pipelines/small.toml"),
    )
    .unwrap();
    let demo = Pipeline::demo().unwrap();
    assert_eq!(small.camera.size(), (160, 120));
    // The same field of view: focal length and principal point scaled by 1/4.
    match (&small.camera.lens.model, &demo.camera.lens.model) {
        (LensModel::Pinhole(s), LensModel::Pinhole(d)) => {
            assert_eq!((s.fx, s.fy), (d.fx / 4.0, d.fy / 4.0));
            assert_eq!((s.cx, s.cy), (d.cx / 4.0, d.cy / 4.0));
            assert_eq!(s.distortion, d.distortion);
        }
        other => panic!("{other:?}"),
    }
    // Everything else is the demo's: the typed edit rewrote the file without losing a value.
    assert_eq!(small.file.camera.pose, demo.file.camera.pose);
    assert_eq!(
        (
            &small.file.dome,
            &small.file.bake,
            &small.file.scene,
            &small.file.run
        ),
        (
            &demo.file.dome,
            &demo.file.bake,
            &demo.file.scene,
            &demo.file.run
        )
    );
    let tiny = Pipeline::from_str(
        &relight::fuzz::tiny_pipeline_text(),
        Path::new("pipelines/tiny.toml"),
    )
    .unwrap();
    assert_eq!(tiny.camera.size(), (80, 60));
    assert_eq!(tiny.dome.len(), 25);
    assert_eq!(tiny.file.bake.strata, 1);
}
