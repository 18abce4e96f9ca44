//! Footage as an image sequence: a directory or a glob of PNG, JPEG or OpenEXR frames, in the
//! natural order of their names (`frame_9` before `frame_10`), timed by a frame rate or by a
//! sidecar file of one timestamp a frame.
//!
//! PNG and JPEG frames are 8-bit sRGB; EXR frames are linear (a probe's HDR frames, or a camera's
//! that the source encodes to sRGB with the compositor's exact table encoder). The sidecar holds
//! one number a line, the frame's time in seconds, in the frames' order (blank lines and lines
//! from `#` on are skipped); there must be one a frame, never decreasing. A frame that cannot be
//! read, or whose size differs from the first's, is left out with a warning for the run report.

use crate::stream::{Pace, SourceError, StreamClock};
use std::cmp::Ordering;
use std::path::{Path, PathBuf};

/// One frame's pixels as read.
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    /// `3·w·h` sRGB bytes (PNG, JPEG).
    Srgb8(Vec<u8>),
    /// `3·w·h` linear floats (EXR).
    Linear(Vec<f32>),
}

/// The extensions read, lower case.
const EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "exr"];

fn is_frame(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

fn is_exr(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

/// Names compared as a person would: runs of digits by their value, the rest by character.
pub fn natural_order(a: &str, b: &str) -> Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let da = a.iter().take_while(|c| c.is_ascii_digit()).count();
                let db = b.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (&a[..da], &b[..db]);
                let strip = |n: &'_ [u8]| -> usize { n.iter().take_while(|&&c| c == b'0').count() };
                let (ta, tb) = (&na[strip(na)..], &nb[strip(nb)..]);
                let o = ta.len().cmp(&tb.len()).then_with(|| ta.cmp(tb));
                if o != Ordering::Equal {
                    return o;
                }
                (a, b) = (&a[da..], &b[db..]);
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                (a, b) = (&a[1..], &b[1..]);
            }
        }
    }
}

/// The frames `path` names: a directory's PNG, JPEG and EXR files, or a glob's matches, in
/// natural order.
///
/// # Errors
/// [`SourceError`] naming `path`: unreadable, a bad pattern, or no frames.
pub fn list_frames(path: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let text = path.to_string_lossy();
    let mut files: Vec<PathBuf> = if text.contains(['*', '?', '[']) {
        glob::glob(&text)
            .map_err(|e| SourceError::Format {
                path: path.to_path_buf(),
                why: format!("not a glob pattern: {e}"),
            })?
            .filter_map(Result::ok)
            .filter(|p| p.is_file())
            .collect()
    } else {
        std::fs::read_dir(path)
            .map_err(|e| SourceError::Io {
                path: path.to_path_buf(),
                source: e,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && is_frame(p))
            .collect()
    };
    files.sort_by(|a, b| natural_order(&a.to_string_lossy(), &b.to_string_lossy()));
    if files.is_empty() {
        return Err(SourceError::Format {
            path: path.to_path_buf(),
            why: "no PNG, JPEG or EXR frames there (expected a directory of frames or a glob \
                  such as frames/*.png)"
                .into(),
        });
    }
    Ok(files)
}

/// The sidecar `path`'s timestamps, seconds → nanoseconds, checked against `frames`.
///
/// # Errors
/// [`SourceError`] naming the file and the line.
pub fn read_timestamps(path: &Path, frames: usize) -> Result<Vec<u64>, SourceError> {
    let text = crate::bounds::read_text(path, crate::bounds::MAX_TEXT_FILE).map_err(|e| {
        SourceError::Io {
            path: path.to_path_buf(),
            source: e,
        }
    })?;
    let bad = |why: String| SourceError::Format {
        path: path.to_path_buf(),
        why,
    };
    let mut out: Vec<u64> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let v = line.split('#').next().unwrap_or("").trim();
        if v.is_empty() {
            continue;
        }
        let t: f64 = v
            .parse()
            .map_err(|_| bad(format!("line {}: {v:?} is not a time in seconds", k + 1)))?;
        if !(t.is_finite() && (0.0..1e9).contains(&t)) {
            return Err(bad(format!(
                "line {}: {t} s is not a time from 0 to 10^9 s",
                k + 1
            )));
        }
        let ns = (t * 1e9).round() as u64;
        if out.last().is_some_and(|&l| ns < l) {
            return Err(bad(format!(
                "line {}: {t} s is before the frame above it (timestamps must not decrease)",
                k + 1
            )));
        }
        out.push(ns);
    }
    if out.len() != frames {
        return Err(bad(format!(
            "{} timestamps for {frames} frames: expected one a frame",
            out.len()
        )));
    }
    Ok(out)
}

/// Width and height of the frame `path`.
fn frame_size(path: &Path) -> Result<(u32, u32), String> {
    if is_exr(path) {
        let (w, h) = crate::image_io::exr_size(path)?;
        Ok((
            u32::try_from(w).map_err(|e| e.to_string())?,
            u32::try_from(h).map_err(|e| e.to_string())?,
        ))
    } else {
        image::image_dimensions(path).map_err(|e| e.to_string())
    }
}

/// The pixels of the frame `path`, which must be `size`.
fn read_frame(path: &Path, size: (u32, u32)) -> Result<Pixels, String> {
    let (got, px) = if is_exr(path) {
        let (w, h, px) = crate::image_io::read_exr_rgb(path)?;
        (
            (w as u32, h as u32),
            Pixels::Linear(px.into_iter().flatten().collect()),
        )
    } else {
        let img = image::open(path).map_err(|e| e.to_string())?.to_rgb8();
        (img.dimensions(), Pixels::Srgb8(img.into_raw()))
    };
    if got != size {
        return Err(format!(
            "it is {}x{}, but the sequence's first frame is {}x{}",
            got.0, got.1, size.0, size.1
        ));
    }
    Ok(px)
}

/// An image sequence as a paced, optionally looping stream of frames.
pub struct ImageSequence {
    what: PathBuf,
    files: Vec<PathBuf>,
    times_ns: Vec<u64>,
    size: (u32, u32),
    next: usize,
    clock: StreamClock,
    looped: bool,
    /// Stream time added to this pass's times (the earlier passes' spans).
    offset_ns: u64,
    /// The mean frame interval, what a pass adds after its last frame.
    interval_ns: u64,
    timing: String,
    /// Frames delivered, over every pass.
    pub seq: u64,
    delivered_this_pass: usize,
    warnings: Vec<String>,
}

impl ImageSequence {
    /// The frames `path` names ([`list_frames`]), at `fps` or at the times in the sidecar
    /// `timestamps`, paced by `pace`, starting over at the end if `looped`.
    ///
    /// # Errors
    /// [`SourceError`] naming the directory, the sidecar or the first frame.
    pub fn open(
        path: &Path,
        fps: f64,
        timestamps: Option<&Path>,
        pace: Pace,
        looped: bool,
    ) -> Result<Self, SourceError> {
        let files = list_frames(path)?;
        let size = frame_size(&files[0]).map_err(|why| SourceError::Format {
            path: files[0].clone(),
            why,
        })?;
        crate::bounds::image("an image sequence's frame", size.0.into(), size.1.into()).map_err(
            |e| SourceError::Format {
                path: files[0].clone(),
                why: e.to_string(),
            },
        )?;
        let fps = crate::bounds::fps("images fps", fps).map_err(|e| SourceError::Format {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
        let (times_ns, timing) = match timestamps {
            Some(t) => (
                read_timestamps(t, files.len())?,
                format!("timed by {}", t.display()),
            ),
            None => (
                (0..files.len())
                    .map(|k| (k as f64 / fps * 1e9).round() as u64)
                    .collect(),
                format!("at {fps} fps"),
            ),
        };
        let n = times_ns.len() as u64;
        let span = times_ns.last().copied().unwrap_or(0) - times_ns[0];
        let interval_ns = if n > 1 {
            span / (n - 1)
        } else {
            (1e9 / fps).round() as u64
        };
        Ok(Self {
            what: path.to_path_buf(),
            files,
            times_ns,
            size,
            next: 0,
            clock: StreamClock::new(pace),
            looped,
            offset_ns: 0,
            interval_ns: interval_ns.max(1),
            timing,
            seq: 0,
            delivered_this_pass: 0,
            warnings: Vec::new(),
        })
    }

    /// Frame size (the first frame's).
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// One line for the run report.
    pub fn describe(&self) -> String {
        format!(
            "images {} ({} frames of {}x{}, {})",
            self.what.display(),
            self.files.len(),
            self.size.0,
            self.size.1,
            self.timing
        )
    }

    /// The next readable frame, paced: its stream time and pixels; `None` at the end.
    ///
    /// # Errors
    /// [`SourceError`] when a looping sequence has no readable frame at all.
    pub fn next_frame(&mut self) -> Result<Option<(u64, Pixels)>, SourceError> {
        loop {
            if self.next == self.files.len() {
                if !self.looped {
                    return Ok(None);
                }
                if self.delivered_this_pass == 0 {
                    return Err(SourceError::Format {
                        path: self.what.clone(),
                        why: "no frame of the sequence could be read".into(),
                    });
                }
                let last = self.times_ns.last().copied().unwrap_or(0);
                self.offset_ns += last - self.times_ns[0] + self.interval_ns;
                self.next = 0;
                self.delivered_this_pass = 0;
            }
            let k = self.next;
            self.next += 1;
            match read_frame(&self.files[k], self.size) {
                Ok(px) => {
                    let ts = (self.times_ns[k] - self.times_ns[0]).saturating_add(self.offset_ns);
                    self.clock.wait(ts);
                    self.seq += 1;
                    self.delivered_this_pass += 1;
                    return Ok(Some((ts, px)));
                }
                Err(why) => {
                    if self.seq < self.files.len() as u64 || !self.looped {
                        self.warnings.push(format!(
                            "{}: frame {k} left out: {why}",
                            self.files[k].display()
                        ));
                    }
                }
            }
        }
    }

    /// What went wrong without stopping the stream.
    pub fn warnings(&self) -> Vec<String> {
        self.warnings.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_sort_as_a_person_reads_them() {
        let mut v = vec!["f10.png", "f9.png", "f010b.png", "f1.png", "g.png", "f.png"];
        v.sort_by(|a, b| natural_order(a, b));
        assert_eq!(
            v,
            ["f.png", "f1.png", "f9.png", "f10.png", "f010b.png", "g.png"]
        );
    }

    #[test]
    fn timestamps_are_checked_against_the_frames() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("t.txt");
        std::fs::write(&f, "# seconds\n0.0\n0.04 # second\n\n0.08\n").unwrap();
        assert_eq!(read_timestamps(&f, 3).unwrap(), [0, 40_000_000, 80_000_000]);
        let e = read_timestamps(&f, 4).unwrap_err().to_string();
        assert!(e.contains("3 timestamps for 4 frames"), "{e}");
        std::fs::write(&f, "0.0\n0.5\n0.2\n").unwrap();
        let e = read_timestamps(&f, 3).unwrap_err().to_string();
        assert!(
            e.contains("line 3") && e.contains("before the frame above"),
            "{e}"
        );
        std::fs::write(&f, "0.0\nsoon\n").unwrap();
        let e = read_timestamps(&f, 2).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("\"soon\""), "{e}");
    }
}
