//! `relight bake`.

use super::progress;
use relight::bake::BakedFrames;
use relight::bundle::Shard;
use relight::cache::Cached;
use relight::config::Pipeline;
use std::path::{Path, PathBuf};

/// Bake `pipeline` (or one shard of it) into `output` (default `<stem>.bundle`, or
/// `<stem>.part-K-of-N.bundle`).
pub fn run(pipeline: &Path, output: Option<PathBuf>, shard: Option<Shard>) -> anyhow::Result<()> {
    let p = Pipeline::load(pipeline)?;
    let output = output.unwrap_or_else(|| {
        let stem = pipeline.file_stem().unwrap_or_default().to_string_lossy();
        PathBuf::from(match shard {
            Some(s) => format!("{stem}.part-{}-of-{}.bundle", s.index, s.count),
            None => format!("{stem}.bundle"),
        })
    });
    let (frames, bytes) = bake_shard_to(&p, &output, shard)?;
    eprintln!(
        "baked {} over {} object + {} influence pixels{} in {:.1} s -> {} ({:.1} MB)",
        sources(&p, frames.cells),
        frames.object_pixels(),
        frames.influence_pixels(),
        shard.map_or(String::new(), |s| format!(" (shard {s})")),
        frames.seconds,
        output.display(),
        bytes as f64 / 1e6
    );
    Ok(())
}

/// `relight bake merge`: the parts into `output`.
pub fn merge(parts: &[PathBuf], output: &Path) -> anyhow::Result<()> {
    let bytes = relight::bundle::merge(parts, output)?;
    eprintln!(
        "merged {} parts -> {} ({:.1} MB)",
        parts.len(),
        output.display(),
        bytes as f64 / 1e6
    );
    Ok(())
}

/// Bake a loaded pipeline (or one shard of it) into `output` with a progress bar; returns the
/// frames and the file size.
fn bake_shard_to(
    p: &Pipeline,
    output: &Path,
    shard: Option<Shard>,
) -> anyhow::Result<(BakedFrames, u64)> {
    let (w, h) = p.camera.size();
    let [bw, bh] = p.file.bake.tile;
    let blocks = relight::bake::blocks(w, h, p.file.bake.tile);
    let own = blocks
        .iter()
        .filter(|&&(x, y)| shard.is_none_or(|s| s.owns(x / bw.max(1), y / bh.max(1))))
        .count();
    let bar = progress::count("bake", own as u64, "tiles");
    let r = relight::cache::bake_shard_to(p, output, shard, &|n| bar.set_position(n))?;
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
            "baked {} in {seconds:.1} s -> {} ({:.1} MB)",
            sources(p, cells),
            path.display(),
            bytes as f64 / 1e6
        ),
    }
    Ok(b)
}

/// The `n` sources a bake of `p` made, by kind: "400 cells", or on a nested dome "6600 sources
/// (100 coarse + 6400 fine cells + 100 bounce sources)".
fn sources(p: &Pipeline, n: usize) -> String {
    let coarse = p.file.dome.cells as usize;
    match p.file.bake.fine_split {
        None => format!("{n} cells"),
        Some(k) => {
            let fine = coarse * (k as usize).pow(2);
            let bounce = n.saturating_sub(coarse + fine);
            let tail = if bounce > 0 {
                format!(" + {bounce} bounce sources")
            } else {
                String::new()
            };
            format!("{n} sources ({coarse} coarse + {fine} fine cells{tail})")
        }
    }
}
