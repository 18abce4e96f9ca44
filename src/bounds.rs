//! Bounds on every number that a file or a flag can carry, checked before anything is allocated or
//! built, and the one way relight reads a whole file (regular files only, with a size cap).
//!
//! Each bound is a named constant with the reason it is where it is. A value outside its bound is an
//! [`OutOfBounds`] that says which key or flag, the value, and the allowed range; the caller adds the
//! file.

use std::io::Read;
use std::path::Path;

/// Largest image side, pixels (camera, probe, environment map, recording): 16 384 is four times a
/// 4K frame's width and the largest texture side common GPUs take.
pub const MAX_SIDE: u64 = 16_384;

/// Largest image, pixels: 2^25 ≈ 33.5 Mpx, just over 8K UHD (7680 × 4320 = 33.2 Mpx). A 4K probe
/// frame in f32 RGB is 100 MB; the bound keeps one frame under 400 MB.
pub const MAX_PIXELS: u64 = 1 << 25;

/// Most cells a pipeline file or a bundle may ask for on one dome level (coarse, or fine = coarse ×
/// split²). 2^17 = 131 072 is 20 × the demo's 6400 fine cells; a 640 × 480 f16 bundle of that many
/// full frames would be 240 GB, so a larger dome is a typo, not a plan.
pub const MAX_CELLS: u64 = 1 << 17;

/// Most cells the library builds a dome of ([`crate::dome::Dome::new`]): the truth renderer's
/// reference quadratures use up to 2^18; 2^20 keeps every index and count far from `u32`'s limit.
pub const MAX_DOME_CELLS: u64 = 1 << 20;

/// Most frames in flight per ring. Two is the default; past a few dozen a ring only adds latency,
/// and every slot holds a full frame (a 4K RGB frame is 25 MB).
pub const MAX_RING: u64 = 64;

/// Most keyframes of a synthetic day (`[run] day_keyframes`): each is a truth-rendered frame.
pub const MAX_DAY_KEYFRAMES: u64 = 256;

/// Largest sensor noise of the synthetic sources, in multiples of the stated sensor's (100×:
/// 100 % of full scale, nothing left to see).
pub const MAX_NOISE: f64 = 100.0;

/// Frame rates, frames per second: from one frame every 10 s (a slow probe) to 10 000 (a high-speed
/// camera; the tests run synthetic sources at 2000 to find the pipeline's own ceiling). Outside this a
/// frame interval underflows or overflows a `Duration`.
pub const MIN_FPS: f64 = 0.1;
/// See [`MIN_FPS`].
pub const MAX_FPS: f64 = 10_000.0;

/// Longest `--duration` and synthetic day, seconds: 10^7 s ≈ 116 days. (No duration means "until the
/// source ends or Ctrl-C".)
pub const MAX_DURATION_S: f64 = 1e7;

/// Largest text file read whole (pipeline, `extends`, calibration): 4 MiB. The largest real one, an
/// OpenCV calibration with every optional matrix, is a few kB.
pub const MAX_TEXT_FILE: u64 = 4 << 20;

/// Most segments of a procedural shape (sphere, cylinder, torus): 1024 around gives a sphere of
/// half a million vertices, far finer than a pixel of any camera relight bakes for.
pub const MAX_SEGMENTS: u64 = 1024;

/// Most strata per side of a bake's jittered grid: 64² = 4096 rays per pixel and cell; the demo
/// uses 4.
pub const MAX_STRATA: u64 = 64;

/// Largest mesh file (OBJ) a scene may load: 256 MiB, about 4 million triangles of text; a scene
/// proxy or a virtual object for a live composite is thousands.
pub const MAX_MESH_FILE: u64 = 256 << 20;

/// Largest gap between two consecutive timestamps of a recording, nanoseconds (60 s). A replay paced
/// by timestamps sleeps across each gap, so a corrupt timestamp must not be able to park it for a
/// year.
pub const MAX_TIMESTAMP_GAP_NS: u64 = 60_000_000_000;

/// A value outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value} is out of bounds: expected {expected}")]
pub struct OutOfBounds {
    /// The key or flag (`[run] ring`, `--duration`, `image width`).
    pub key: String,
    /// The value as given.
    pub value: String,
    /// The allowed range, in words.
    pub expected: String,
}

impl OutOfBounds {
    fn new(key: &str, value: impl std::fmt::Display, expected: String) -> Self {
        Self {
            key: key.to_string(),
            value: value.to_string(),
            expected,
        }
    }
}

/// `v` if it is finite and in `lo..=hi`.
///
/// # Errors
/// [`OutOfBounds`] naming `key`.
pub fn real(key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, OutOfBounds> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(OutOfBounds::new(
            key,
            v,
            format!("a finite number in {lo}..={hi}"),
        ))
    }
}

/// `v` if it is in `lo..=hi`.
///
/// # Errors
/// [`OutOfBounds`] naming `key`.
pub fn whole(key: &str, v: u64, lo: u64, hi: u64) -> Result<u64, OutOfBounds> {
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(OutOfBounds::new(key, v, format!("{lo}..={hi}")))
    }
}

/// A frame rate in [`MIN_FPS`]`..=`[`MAX_FPS`].
///
/// # Errors
/// [`OutOfBounds`] naming `key`.
pub fn fps(key: &str, v: f64) -> Result<f64, OutOfBounds> {
    real(key, v, MIN_FPS, MAX_FPS)
}

/// A duration in seconds, positive and at most [`MAX_DURATION_S`].
///
/// # Errors
/// [`OutOfBounds`] naming `key`.
pub fn seconds(key: &str, v: f64) -> Result<std::time::Duration, OutOfBounds> {
    if v.is_finite() && v > 0.0 && v <= MAX_DURATION_S {
        Ok(std::time::Duration::from_secs_f64(v))
    } else {
        Err(OutOfBounds::new(
            key,
            v,
            format!("a number of seconds in (0, {MAX_DURATION_S:e}]"),
        ))
    }
}

/// An image size: each side in `1..=`[`MAX_SIDE`], at most [`MAX_PIXELS`] pixels.
///
/// # Errors
/// [`OutOfBounds`] naming `what`.
pub fn image(what: &str, width: u64, height: u64) -> Result<(), OutOfBounds> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(OutOfBounds::new(
            what,
            format!("{width}x{height}"),
            format!("each side in 1..={MAX_SIDE}"),
        ));
    }
    if width * height > MAX_PIXELS {
        return Err(OutOfBounds::new(
            what,
            format!("{width}x{height} ({} pixels)", width * height),
            format!("at most {MAX_PIXELS} pixels"),
        ));
    }
    Ok(())
}

/// Read a whole text file: a regular file (a symbolic link to one is followed) of at most `cap`
/// bytes. Devices, pipes and directories are refused before a byte is read, so `/dev/zero` cannot
/// make a read unbounded.
///
/// # Errors
/// An [`std::io::Error`] whose message says what is wrong (the caller names the file): not found,
/// not a regular file, larger than `cap`, not UTF-8.
pub fn read_text(path: &Path, cap: u64) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind};
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            "not a regular file (a device, pipe or directory)",
        ));
    }
    if meta.len() > cap {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!("is {} bytes, more than the {cap} allowed", meta.len()),
        ));
    }
    let mut text = String::new();
    // `take` also bounds a file that grows while it is read.
    file.take(cap + 1).read_to_string(&mut text)?;
    if text.len() as u64 > cap {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!("grew past the {cap} bytes allowed while it was read"),
        ));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_rejects_non_finite_and_outside() {
        assert!(real("k", f64::NAN, 0.0, 1.0).is_err());
        assert!(real("k", f64::INFINITY, 0.0, f64::MAX).is_err());
        assert!(real("k", -0.1, 0.0, 1.0).is_err());
        assert_eq!(real("k", 0.5, 0.0, 1.0), Ok(0.5));
        let e = fps("[run.camera] fps", 1e-300).unwrap_err().to_string();
        assert!(e.contains("fps") && e.contains("0.1..=10000"), "{e}");
    }

    #[test]
    fn seconds_bounds() {
        for bad in [f64::NAN, f64::INFINITY, 1e30, -1.0, 0.0] {
            assert!(seconds("--duration", bad).is_err(), "{bad}");
        }
        assert_eq!(
            seconds("--duration", 1.5),
            Ok(std::time::Duration::from_millis(1500))
        );
    }

    #[test]
    fn image_bounds() {
        assert!(image("probe", 640, 480).is_ok());
        assert!(image("probe", 0, 480).is_err());
        assert!(image("probe", MAX_SIDE + 1, 1).is_err());
        assert!(image("probe", MAX_SIDE, MAX_SIDE).is_err());
    }

    #[test]
    fn read_text_refuses_devices_and_large_files() {
        let e = read_text(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("big.toml");
        std::fs::write(&f, vec![b'#'; 100]).unwrap();
        assert!(read_text(&f, 100).is_ok());
        let e = read_text(&f, 99).unwrap_err();
        assert!(e.to_string().contains("100 bytes"), "{e}");
    }
}
