//! `relight bake`.

use super::progress;
use relight::bake::BakedFrames;
use relight::cache::Cached;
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
    let r = relight::cache::bake_to(p, output, &|n| bar.set_position(n))?;
    bar.finish_and_clear();
    Ok(r)
}

/// The bundle at `path` if it was baked from this scene, else bake it there (with a progress bar,
/// and `inspect` output beside it).
pub fn cached_bundle(p: &Pipeline, path: &Path) -> anyhow::Result<relight::bundle::Bundle> {
    let (w, h) = p.camera.size();
    let bar = progress::count(
        "bake",
        relight::bake::blocks(w, h, p.file.bake.tile).len() as u64,
        "tiles",
    );
    let (b, how) = relight::cache::cached(p, path, &|n| bar.set_position(n))?;
    bar.finish_and_clear();
    match how {
        Cached::Hit => eprintln!("using cached {}", path.display()),
        Cached::Baked {
            cells,
            seconds,
            bytes,
        } => eprintln!(
            "baked {cells} cells in {seconds:.1} s -> {} ({:.1} MB)",
            path.display(),
            bytes as f64 / 1e6
        ),
    }
    Ok(b)
}
