//! Shared test helpers: a reduced demo scene and temporary files.

#![allow(dead_code)]

pub mod stream;

use relight::config::Pipeline;
use std::path::{Path, PathBuf};

/// The demo pipeline at 160×120 (same scene, same field of view): the same math as 640×480 at 1/16
/// of the cost.
pub fn small_demo_text() -> String {
    relight::config::small_demo_text()
}

/// A checked text edit of a fixture: `replace`, but a pattern that is not there is a failure, not
/// a silent no-op (an edit of the demo file that stops matching would otherwise test the unedited
/// file).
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

/// The small demo, loaded.
pub fn small_demo() -> Pipeline {
    Pipeline::from_str(&small_demo_text(), Path::new("tests/small-demo.toml")).expect("small demo")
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
