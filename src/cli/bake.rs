//! `relight bake`.

use super::progress;
use anyhow::Context;
use relight::bake::{BakedFrames, bake};
use relight::bundle::write_bundle;
use relight::config::Pipeline;
use std::path::{Path, PathBuf};

/// Bake `pipeline` into `output` (default `<stem>.bundle`).
pub fn run(pipeline: &Path, output: Option<PathBuf>) -> anyhow::Result<()> {
    let p = Pipeline::load(pipeline)?;
    let output = output.unwrap_or_else(|| {
        PathBuf::from(pipeline.file_stem().unwrap_or_default()).with_extension("bundle")
    });
    let (frames, bytes) = bake_to(&p, &output)?;
    eprintln!(
        "baked {} cells over {} object + {} influence pixels in {:.1} s -> {} ({:.1} MB)",
        frames.cells,
        frames.object_pixels(),
        frames.influence_pixels(),
        frames.seconds,
        output.display(),
        bytes as f64 / 1e6
    );
    Ok(())
}

/// Bake a loaded pipeline into `output` with a progress bar; returns the frames and the file size.
pub fn bake_to(p: &Pipeline, output: &Path) -> anyhow::Result<(BakedFrames, u64)> {
    let (w, h) = p.camera.size();
    let bar = progress::count(
        "bake",
        relight::bake::blocks(w, h, p.file.bake.tile).len() as u64,
        "tiles",
    );
    let frames = bake(&p.camera, &p.scene, &p.dome, &p.file.bake, &|n| {
        bar.set_position(n)
    })
    .with_context(|| format!("baking {}", p.path.display()))?;
    bar.finish_and_clear();
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let camera = serde_json::to_value(&p.file.camera)?;
    let bytes = write_bundle(
        output,
        &frames,
        &p.dome,
        &p.file.bake,
        camera,
        p.scene_hash(),
    )?;
    Ok((frames, bytes))
}

/// The bundle at `path` if it was baked from this scene, else bake it there (with `inspect` output
/// beside it).
pub fn cached_bundle(p: &Pipeline, path: &Path) -> anyhow::Result<relight::bundle::Bundle> {
    use relight::bundle::Bundle;
    if let Some(b) = Bundle::open(path)
        .ok()
        .filter(|b| b.header().scene_hash == p.scene_hash())
    {
        eprintln!("using cached {}", path.display());
        return Ok(b);
    }
    let (frames, bytes) = bake_to(p, path)?;
    eprintln!(
        "baked {} cells in {:.1} s -> {} ({:.1} MB)",
        frames.cells,
        frames.seconds,
        path.display(),
        bytes as f64 / 1e6
    );
    let b = Bundle::open(path)?;
    std::fs::write(
        path.with_extension("inspect.json"),
        serde_json::to_string_pretty(&super::inspect::describe(&b))?,
    )?;
    Ok(b)
}
