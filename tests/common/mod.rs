//! Shared test helpers: a reduced demo scene and temporary files.

#![allow(dead_code)]

pub mod stream;

use relight::config::Pipeline;
use std::path::{Path, PathBuf};

/// The demo pipeline at 160×120 (same scene, same field of view): the same math as 640×480 at 1/16
/// of the cost.
pub fn small_demo_text() -> String {
    relight::demo::small_demo_text()
}

/// A TOML fixture edited by key ([`relight::config::TomlEdit`]): a key that is not where the edit
/// says fails the test at the edit, so a fixture cannot silently stay the unedited file.
#[derive(Debug, Clone)]
pub struct Fixture(relight::config::TomlEdit);

impl Fixture {
    /// The small demo ([`small_demo_text`]).
    pub fn small_demo() -> Self {
        Self(relight::demo::small_demo())
    }

    /// Any TOML text.
    #[track_caller]
    pub fn parse(text: &str) -> Self {
        Self(relight::config::TomlEdit::parse(text).expect("fixture is TOML"))
    }

    /// Replace the value at `path` (which must be there).
    #[track_caller]
    pub fn set(self, path: &str, v: impl Into<toml::Value>) -> Self {
        Self(
            self.0
                .set(path, v)
                .unwrap_or_else(|e| panic!("fixture edit: {e}")),
        )
    }

    /// Add `path` (its table must be there, the key must not).
    #[track_caller]
    pub fn add(self, path: &str, v: impl Into<toml::Value>) -> Self {
        Self(
            self.0
                .add(path, v)
                .unwrap_or_else(|e| panic!("fixture edit: {e}")),
        )
    }

    /// [`set`](Self::set) to a value written as TOML (`"{ frames = 400 }"`).
    #[track_caller]
    pub fn set_toml(self, path: &str, v: &str) -> Self {
        self.set(path, relight::config::edit::value(v))
    }

    /// [`add`](Self::add) of a value written as TOML.
    #[track_caller]
    pub fn add_toml(self, path: &str, v: &str) -> Self {
        self.add(path, relight::config::edit::value(v))
    }

    /// The file's text.
    pub fn text(&self) -> String {
        self.0.text()
    }
}

/// A checked text edit of a fixture that is not TOML (OpenCV YAML): `replace`, but a pattern that is
/// not there is a failure, not a silent no-op. TOML fixtures use [`Fixture`].
pub trait Edit {
    /// `self` with every `from` replaced by `to`.
    ///
    /// # Panics
    /// If `from` does not occur.
    fn edit(&self, from: &str, to: &str) -> String;
}

impl Edit for str {
    #[track_caller]
    fn edit(&self, from: &str, to: &str) -> String {
        assert!(
            self.contains(from),
            "fixture edit: {from:?} is not in the text"
        );
        self.replace(from, to)
    }
}

/// Write `text` as `name` into `dir` and return its path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write fixture");
    p
}

/// The small demo's checker floor with the real post of `pipelines/shadows.toml` beside the
/// stool (the scene of the textured-floor albedo tests), as TOML to edit further.
pub fn checker_with_post() -> relight::config::TomlEdit {
    let post = relight::config::TomlEdit::parse(relight::demo::SHADOWS_PIPELINE)
        .expect("shadows.toml is TOML")
        .get("scene.proxy")
        .cloned()
        .expect("shadows.toml has a proxy");
    relight::demo::small_demo()
        .add("scene.proxy", post)
        .expect("the small demo has no proxy")
}

/// The small demo, loaded.
pub fn small_demo() -> Pipeline {
    Pipeline::from_str(&small_demo_text(), Path::new("tests/small-demo.toml")).expect("small demo")
}

/// The small demo on a nested dome with one bounce: 36 coarse cells split `split × split`, 2 × 2
/// strata per fine cell, `samples` bounce paths a pixel, and its bounce sources as a basis within
/// residual `basis` (`[bake] bounce_basis`; 0: one per coarse cell).
pub fn nested_bounce(split: u32, samples: u32, basis: f64) -> Pipeline {
    let mut f = Fixture::small_demo()
        .set("dome.cells", 36)
        .set("bake.strata", 2)
        .add("bake.fine_split", split)
        .add("bake.bounces", 1)
        .add("bake.bounce_samples", samples);
    if basis > 0.0 {
        f = f.add("bake.bounce_basis", basis);
    }
    Pipeline::from_str(&f.text(), Path::new("tests/nested-bounce.toml")).expect("nested bounce")
}

/// Bake `p` into `dir/name` and open the bundle.
pub fn baked(p: &Pipeline, dir: &Path, name: &str) -> relight::bundle::Bundle {
    let frames =
        relight::bake::bake(&p.camera, &p.scene, &p.dome, &p.file.bake, &|_| {}).expect("bake");
    let path = dir.join(name);
    relight::bundle::write_bundle(
        &path,
        &frames,
        &p.dome,
        &p.file.bake,
        serde_json::Value::Null,
        0,
    )
    .expect("write");
    relight::bundle::Bundle::open(&path).expect("open")
}

/// The truth renderer's image of the small demo under `env` with one bounce (64 paths a pixel,
/// `cells` quadrature cells at the pixels, 1024 at path vertices).
pub fn one_bounce_truth(
    p: &relight::config::Pipeline,
    env: &dyn relight::env::Environment,
    cells: u32,
) -> relight::eval::truth::TruthImages {
    let q =
        relight::eval::truth::Quadrature::new(env, relight::dome::Domain::UpperHemisphere, cells)
            .unwrap();
    let vertex =
        relight::eval::truth::Quadrature::new(env, relight::dome::Domain::UpperHemisphere, 1024)
            .unwrap();
    relight::eval::truth::render_with_bounces(
        &p.camera,
        &p.scene,
        &q,
        &relight::eval::truth::TruthBounces {
            bounces: 1,
            paths: 64,
            seed: 5,
            vertex: &vertex,
        },
        &|_| {},
    )
}

/// Every cell of `b` blended with `r` (the tiled blend).
pub fn blend_all(b: &relight::bundle::Bundle, r: &[glam::Vec3]) -> relight::blend::BlendSums {
    let kept: Vec<u32> = (0..b.sources() as u32).collect();
    let mut sums = relight::blend::BlendSums::default();
    relight::blend::tiled::blend_into(b, r, &kept, &mut sums);
    sums
}

/// A point of the ground at `(x, y)`, white, looking up (as a camera ray finds it).
pub fn ground_point(x: impl Into<f64>, y: impl Into<f64>) -> relight::scene::SurfacePoint {
    relight::scene::SurfacePoint {
        position: glam::Vec3::new(x.into() as f32, y.into() as f32, 0.0),
        normal: glam::Vec3::Z,
        geometric_normal: glam::Vec3::Z,
        albedo: glam::Vec3::ONE,
        specular: None,
        kind: relight::scene::SurfaceKind::Ground,
        t: 1.0,
    }
}

/// `fixture` with the shipped room (`pipelines/room-near.obj`) as its `[near]`, the probe where
/// `pipelines/room-near.toml` has it, `model` the room's model ("map" or "distant").
pub fn in_the_shipped_room(fixture: Fixture, model: &str) -> Fixture {
    fixture.add_toml(
        "near",
        &format!(
            "{{ room = \"room-near.obj\", probe-position = [0.35, 0.55, 0.8], model = \
             \"{model}\" }}"
        ),
    )
}

/// `s` with every sum multiplied by `k` (the object radiances left out).
pub fn scaled_sums(s: &relight::blend::BlendSums, k: f32) -> relight::blend::BlendSums {
    let f = |v: &Vec<[f32; 3]>| v.iter().map(|x| x.map(|c| c * k)).collect();
    relight::blend::BlendSums {
        object: f(&s.object),
        unshadowed: f(&s.unshadowed),
        shadow: f(&s.shadow),
        object_radiance: Vec::new(),
    }
}

/// `relight run PIPELINE --policy lossless --backend B --frames N` in `dir` on the CPU and the
/// GPU backends (its sink raw stdout): the two outputs, every frame within one code of each
/// other, and the two reports. The GPU half needs a Vulkan adapter (lavapipe in CI).
pub fn cpu_and_gpu_runs(
    dir: &Path,
    pipeline: &str,
    frames: usize,
    (w, h): (usize, usize),
) -> [serde_json::Value; 2] {
    let run = |backend: &str| {
        let report = dir.join(format!("{backend}.json"));
        let out = assert_cmd::Command::cargo_bin("relight")
            .unwrap()
            .current_dir(dir)
            .args([
                "run",
                pipeline,
                "--policy",
                "lossless",
                "--backend",
                backend,
            ])
            .args(["--frames", &frames.to_string()])
            .args(["--report", report.to_str().unwrap()])
            .assert()
            .success();
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        (out.get_output().stdout.clone(), r)
    };
    let (cpu, cpu_r) = run("cpu");
    let (gpu, gpu_r) = run("gpu");
    assert!(gpu_r["backend"].as_str().unwrap().starts_with("gpu: "));
    assert_eq!(cpu.len(), frames * 3 * w * h);
    assert_eq!(gpu.len(), cpu.len());
    let worst = gpu.iter().zip(&cpu).map(|(a, b)| a.abs_diff(*b)).max();
    assert!(worst <= Some(1), "{worst:?} codes from the CPU backend");
    [cpu_r, gpu_r]
}

/// `relight ARGS… --json rows.json`, run as a user runs it in a fresh directory (it must
/// succeed), and the rows it wrote: the benches' JSON tables (`bench shadows`, `bench harmonics`).
#[track_caller]
pub fn bench_rows(args: &[&str]) -> Vec<serde_json::Value> {
    let dir = tempfile::tempdir().expect("a temporary directory");
    assert_cmd::Command::cargo_bin("relight")
        .expect("the relight binary")
        .current_dir(dir.path())
        .args(args)
        .args(["--json", "rows.json"])
        .assert()
        .success();
    let bytes = std::fs::read(dir.path().join("rows.json")).expect("the bench wrote rows.json");
    serde_json::from_slice(&bytes).expect("rows.json is a JSON array of rows")
}

/// Field `key` of a bench row as a number (the test fails naming the row where it is not one).
#[track_caller]
pub fn row_f64(row: &serde_json::Value, key: &str) -> f64 {
    row[key]
        .as_f64()
        .unwrap_or_else(|| panic!("row has no number {key}: {row}"))
}
