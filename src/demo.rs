//! The embedded demo pipelines (`pipelines/demo*.toml`, `pipelines/shadows.toml`), so that
//! `relight demo` needs no files, and their small variants at 160×120: the fixtures of the
//! demo, the tests, the benches and `relight bench … --quick`. Apart from [`crate::config`], which
//! reads any pipeline file and holds none.

use crate::edit::TomlEdit;

/// The embedded demo pipeline (`pipelines/demo.toml`), so `relight demo` needs no files.
pub const DEMO_PIPELINE: &str = include_str!("../pipelines/demo.toml");

/// The demo with adaptive lighting (`pipelines/demo-adaptive.toml`): what `relight demo` runs.
pub const DEMO_ADAPTIVE_PIPELINE: &str = include_str!("../pipelines/demo-adaptive.toml");

/// The demo with a glossy ball and ring (`pipelines/demo-glossy.toml`), relit from harmonic images.
pub const GLOSSY_PIPELINE: &str = include_str!("../pipelines/demo-glossy.toml");

/// [`GLOSSY_PIPELINE`]'s glossy object in the small demo (160×120), without `[object]`.
pub fn small_glossy_text() -> String {
    let glossy = TomlEdit::parse(GLOSSY_PIPELINE).expect("demo-glossy.toml is TOML");
    let object = glossy
        .get("scene.object")
        .cloned()
        .expect("demo-glossy.toml has [[scene.object]]");
    small_demo()
        .set("scene.object", object)
        .expect("the small demo has an object")
        .text()
}

/// The light-from-shadows demo (`pipelines/shadows.toml`): the demo with a real post on a grey floor.
pub const SHADOWS_PIPELINE: &str = include_str!("../pipelines/shadows.toml");

/// [`SHADOWS_PIPELINE`] at 160×120: the small demo with its floor and real post.
pub fn small_shadows_text() -> String {
    let shadows = TomlEdit::parse(SHADOWS_PIPELINE).expect("shadows.toml is TOML");
    let part = |k: &str| {
        shadows
            .get(k)
            .cloned()
            .unwrap_or_else(|| panic!("shadows.toml has {k}"))
    };
    small_demo()
        .set("scene.ground", part("scene.ground"))
        .and_then(|e| e.add("scene.proxy", part("scene.proxy")))
        .expect("the small demo has a scene")
        .text()
}

/// The demo pipeline at 160×120 (same scene, same field of view): the same math as 640×480 at 1/16
/// of the cost, for the tests and `relight bench trade --quick`.
pub fn small_demo_text() -> String {
    small_demo().text()
}

/// [`small_demo_text`] still to be edited: the demo's lens scaled by 1/4 (focal lengths and
/// principal point alike), everything else as the demo has it.
pub fn small_demo() -> TomlEdit {
    let edit = || -> Result<TomlEdit, crate::edit::EditError> {
        TomlEdit::parse(DEMO_PIPELINE)?
            .set("camera.lens.width", 160)?
            .set("camera.lens.height", 120)?
            .set("camera.lens.fx", 135.0)?
            .set("camera.lens.fy", 135.0)?
            .set("camera.lens.cx", 80.375)?
            .set("camera.lens.cy", 59.75)
    };
    edit().expect("the embedded demo pipeline has a pinhole lens")
}
