//! The command line as a user runs it.

mod common;

use assert_cmd::Command;

fn relight() -> Command {
    Command::cargo_bin("relight").expect("binary")
}

#[test]
fn bake_then_inspect_prints_the_required_fields() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo().set("bake.strata", 2).text();
    let pipeline = common::write(dir.path(), "small.toml", &text);
    let bundle = dir.path().join("small.bundle");
    relight()
        .args([
            "bake",
            pipeline.to_str().unwrap(),
            "-o",
            bundle.to_str().unwrap(),
        ])
        .assert()
        .success();
    let out = relight()
        .args(["inspect", bundle.to_str().unwrap()])
        .assert()
        .success();
    let v: serde_json::Value =
        serde_json::from_slice(&out.get_output().stdout).expect("one JSON object");
    for key in [
        "sources",
        "width",
        "height",
        "region_pixels",
        "bytes",
        "precision",
        "bake_seconds",
        "dense_f32_rgb_bytes",
    ] {
        assert!(v.get(key).is_some(), "inspect lacks {key}: {v}");
    }
    assert_eq!(v["sources"], 400);
    assert_eq!(v["width"], 160);
    assert_eq!(v["precision"], "f16");
    assert!(v["bytes"].as_u64().unwrap() < v["dense_f32_rgb_bytes"].as_u64().unwrap());
    assert!(v["bake_seconds"].as_f64().unwrap() > 0.0);
}

#[test]
fn truth_writes_an_exr_with_both_layers() {
    let dir = tempfile::tempdir().unwrap();
    let pipeline = common::write(dir.path(), "small.toml", &common::small_demo_text());
    let out = dir.path().join("truth.exr");
    relight()
        .args([
            "truth",
            pipeline.to_str().unwrap(),
            "--env",
            "overcast",
            "-o",
            out.to_str().unwrap(),
            "--cells",
            "4096",
            "--png",
        ])
        .assert()
        .success();
    let meta = exr::meta::MetaData::read_from_file(&out, false).expect("readable EXR");
    let names: Vec<String> = meta
        .headers
        .iter()
        .map(|h| {
            h.own_attributes
                .layer_name
                .as_ref()
                .map(|n| n.to_string())
                .unwrap_or_default()
        })
        .collect();
    assert_eq!(names, ["with_object", "without_object"]);
    assert!(dir.path().join("truth.png").exists());
    // An unknown sky is a clear error.
    relight()
        .args([
            "truth",
            pipeline.to_str().unwrap(),
            "--env",
            "rainbow",
            "-o",
            out.to_str().unwrap(),
        ])
        .assert()
        .failure()
        .stderr(predicates_contains("unknown sky \"rainbow\""));
}

#[test]
fn scene_export_writes_obj_and_camera() {
    let dir = tempfile::tempdir().unwrap();
    relight()
        .args([
            "scene",
            "export",
            "pipelines/demo.toml",
            "-o",
            dir.path().to_str().unwrap(),
        ])
        .assert()
        .success();
    let obj = std::fs::read_to_string(dir.path().join("scene.obj")).unwrap();
    let meshes =
        relight::scene::load_obj(&dir.path().join("scene.obj")).expect("exported OBJ loads");
    assert!(obj.contains("o object") && obj.contains("o ground"));
    // The object parts and a two-triangle ground quad.
    let demo = relight::config::Pipeline::demo().unwrap();
    // What `relight demo` runs: the same scene and camera, nested cells, the cut.
    let adaptive = relight::config::Pipeline::demo_adaptive().unwrap();
    assert_eq!(adaptive.file.scene, demo.file.scene);
    assert_eq!(adaptive.file.camera, demo.file.camera);
    assert_eq!(
        (adaptive.dome.len(), adaptive.file.bake.fine_split),
        (100, Some(8))
    );
    assert_eq!(
        adaptive.file.run.cut,
        Some(relight::light::CutBudget::Frames(400))
    );
    assert_eq!(
        meshes.triangles.len(),
        demo.scene.object().mesh().triangles.len() + 2
    );
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("camera.json")).unwrap())
            .unwrap();
    assert_eq!(cam["width"], 640);
    assert_eq!(cam["position"][1], -2.05);
}

#[test]
fn errors_go_to_stderr_with_a_nonzero_exit() {
    relight()
        .args(["inspect", "no/such.bundle"])
        .assert()
        .failure()
        .stderr(predicates_contains("no/such.bundle"));
    relight().arg("--help").assert().success();
}

use predicates::str::PredicateStrExt;

fn predicates_contains(s: &'static str) -> impl predicates::Predicate<[u8]> {
    predicates::str::contains(s).from_utf8()
}

#[test]
fn inspect_reports_both_levels_of_a_nested_bundle() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo()
        .set("dome.cells", 100)
        .set("bake.strata", 1)
        .add("bake.fine_split", 2)
        .text();
    let pipeline = common::write(dir.path(), "nested.toml", &text);
    let bundle = dir.path().join("nested.bundle");
    relight()
        .args(["bake", pipeline.to_str().unwrap(), "-o"])
        .arg(&bundle)
        .assert()
        .success();
    let out = relight().arg("inspect").arg(&bundle).assert().success();
    let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let levels = &v["levels"];
    assert_eq!(v["sources"], 100 + 400);
    assert_eq!(levels["coarse_cells"], 100);
    assert_eq!(levels["fine_cells"], 400);
    assert_eq!(levels["split"], 2);
    let (c, f) = (
        levels["coarse_plane_bytes"].as_u64().unwrap(),
        levels["fine_plane_bytes"].as_u64().unwrap(),
    );
    // The fine level stores its cells' shadows apart: more dense planes than the coarse level.
    assert!(c > 0 && f > c, "coarse {c} B, fine {f} B");
    assert_eq!(v["blend_bytes_all_cells"].as_u64().unwrap(), c + f);
}

#[test]
fn a_cut_budget_on_a_flat_bundle_is_an_error_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo()
        .set("bake.strata", 1)
        .add_toml("run.cut", "{ frames = 400 }")
        .text();
    let pipeline = common::write(dir.path(), "flat.toml", &text);
    let out = relight()
        .current_dir(dir.path())
        .args(["run", pipeline.to_str().unwrap(), "--frames", "1"])
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(
        err.contains("flat.toml") && err.contains("fine_split") && err.contains("400 cells"),
        "{err}"
    );
}
