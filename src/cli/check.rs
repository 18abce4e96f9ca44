//! Arguments and input files checked before any bake, trace or solve starts, so that a misspelt
//! sky or an unwritable output costs a fraction of a second instead of a bake's minutes.
//!
//! Each check returns the message the later use would have given (the sky parser's, the file's
//! path and what was expected): the user sees the same words, only sooner.

use anyhow::Context;
use std::path::Path;

/// `name` opens as a sky: a procedural name (`sunny[:ELEV[:AZ]]`, `sunset[:AZ]`, `overcast`,
/// `room`, …) or a readable lat-long `.exr`; `flag` names the argument in the message.
///
/// # Errors
/// The sky parser's message (the unknown name and the names it knows), or the EXR's path and why
/// it does not read.
pub fn sky(flag: &str, name: &str) -> anyhow::Result<()> {
    relight::env::open_environment(name).with_context(|| format!("{flag} {name}"))?;
    Ok(())
}

/// `path` can be written as a file: not a directory, its folder there (created if missing, as the
/// writer would) and writable (a probe file is created in it and removed).
///
/// # Errors
/// The path, the argument and why it cannot be written.
pub fn output_file(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        anyhow::bail!(
            "{flag} {}: that is a directory; expected a file name to write",
            path.display()
        );
    }
    let dir = match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) => d,
        None => Path::new("."),
    };
    writable_dir(flag, path, dir)
}

/// `path` can be written as a directory of outputs: created if missing, writable.
///
/// # Errors
/// The path, the argument and why it cannot be written.
pub fn output_dir(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.exists() && !path.is_dir() {
        anyhow::bail!(
            "{flag} {}: that is a file; expected a directory to write into",
            path.display()
        );
    }
    writable_dir(flag, path, path)
}

fn writable_dir(flag: &str, path: &Path, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{flag} {}: creating {}", path.display(), dir.display()))?;
    let probe = dir.join(format!(".relight-write-check-{}", std::process::id()));
    std::fs::File::create(&probe).with_context(|| {
        format!(
            "{flag} {}: {} is not writable",
            path.display(),
            dir.display()
        )
    })?;
    // The probe is ours and empty; failing to remove it loses nothing.
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// `path` is a readable file (`what` says what it should be, e.g. "the photo").
///
/// # Errors
/// The path and why it does not open.
pub fn input_file(what: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        anyhow::bail!(
            "{what} {}: that is a directory; expected a file",
            path.display()
        );
    }
    std::fs::File::open(path).with_context(|| format!("reading {what} {}", path.display()))?;
    Ok(())
}

/// A count argument (`--frames`): a whole number, 1 or more.
pub fn at_least_one(s: &str) -> Result<usize, String> {
    let v: usize = s
        .parse()
        .map_err(|e| format!("{s:?} is not a whole number: {e}"))?;
    if v == 0 {
        return Err("0: expected 1 or more".into());
    }
    Ok(v)
}

/// [`at_least_one`] as a `u64` (`relight run --frames`, `relight record --frames`).
pub fn at_least_one_u64(s: &str) -> Result<u64, String> {
    at_least_one(s).map(|v| v as u64)
}

/// [`at_least_one`] as a `u32` (quadrature cells).
pub fn at_least_one_u32(s: &str) -> Result<u32, String> {
    let v = at_least_one(s)?;
    u32::try_from(v).map_err(|_| format!("{v}: expected at most {}", u32::MAX))
}

/// A bench's outputs: `--json FILE` and `--out DIR`, when given.
///
/// # Errors
/// As [`output_file`] and [`output_dir`].
pub fn outputs(json: Option<&Path>, out: Option<&Path>) -> anyhow::Result<()> {
    if let Some(j) = json {
        output_file("--json", j)?;
    }
    if let Some(o) = out {
        output_dir("--out", o)?;
    }
    Ok(())
}

/// Write a bench's rows to `--json FILE` as pretty JSON, creating its folder.
///
/// # Errors
/// The path and what failed.
pub fn write_json<T: serde::Serialize + ?Sized>(path: &Path, rows: &T) -> anyhow::Result<()> {
    use anyhow::Context;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, serde_json::to_string_pretty(rows)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// `file` is an EXR of the camera's `size` (an albedo map, as `relight albedo` writes): its header
/// read, its pixels left for the solver.
///
/// # Errors
/// The path and why it does not read, or its size against the camera's.
pub fn albedo_map(file: &Path, size: (u32, u32)) -> anyhow::Result<()> {
    input_file("the albedo map", file)?;
    let meta = exr::meta::MetaData::read_from_file(file, false)
        .map_err(|e| anyhow::anyhow!("reading the albedo map {}: {e}", file.display()))?;
    let header = meta
        .headers
        .first()
        .ok_or_else(|| anyhow::anyhow!("the albedo map {}: no image in it", file.display()))?;
    let (w, h) = (header.layer_size.width(), header.layer_size.height());
    if (w as u32, h as u32) != size {
        anyhow::bail!(
            "{}: the albedo map is {w}x{h}, but the camera is {}x{} (write it with relight albedo \
             from this pipeline)",
            file.display(),
            size.0,
            size.1
        );
    }
    Ok(())
}

/// The files a pipeline names for its run that the bake does not read: `[run] light`'s albedo
/// map (relative to the pipeline file).
///
/// # Errors
/// As [`albedo_map`].
pub fn pipeline_inputs(p: &relight::config::Pipeline) -> anyhow::Result<()> {
    if let Some(f) = p.file.run.light.albedo_map() {
        let file = p.path.parent().unwrap_or(Path::new(".")).join(f);
        albedo_map(&file, p.camera.size())?;
    }
    Ok(())
}
