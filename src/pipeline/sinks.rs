//! Sinks: where composited frames go.

use crate::stream::{Sink, SourceError, VideoFrame};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Discards frames (for benchmarks).
pub struct NullSink;

impl Sink for NullSink {
    fn write(&mut self, _: &VideoFrame) -> Result<(), SourceError> {
        Ok(())
    }
}

/// Create `dir` if missing and return it.
fn output_dir(dir: &Path) -> Result<PathBuf, SourceError> {
    std::fs::create_dir_all(dir).map_err(|e| SourceError::Io {
        path: dir.to_path_buf(),
        source: e,
    })?;
    Ok(dir.to_path_buf())
}

/// A numbered PNG sequence in a directory.
pub struct PngSink {
    dir: PathBuf,
}

impl PngSink {
    /// Write into `dir` (created if missing).
    ///
    /// # Errors
    /// [`SourceError::Io`] if the directory cannot be made.
    pub fn new(dir: &Path) -> Result<Self, SourceError> {
        Ok(Self {
            dir: output_dir(dir)?,
        })
    }
}

impl Sink for PngSink {
    fn write(&mut self, f: &VideoFrame) -> Result<(), SourceError> {
        let path = self.dir.join(format!("frame_{:06}.png", f.seq));
        crate::image_io::write_png_bytes(&path, f.width, f.height, &f.data).map_err(|e| {
            SourceError::Io {
                path,
                source: std::io::Error::other(e.why),
            }
        })
    }
}

/// A numbered OpenEXR sequence of the composites in linear light (sRGB decoded), for compositing
/// tools that want linear input.
pub struct ExrSink {
    dir: PathBuf,
    decode: [f32; 256],
    linear: Vec<[f32; 3]>,
}

impl ExrSink {
    /// Write into `dir` (created if missing).
    ///
    /// # Errors
    /// [`SourceError::Io`] if the directory cannot be made.
    pub fn new(dir: &Path) -> Result<Self, SourceError> {
        Ok(Self {
            dir: output_dir(dir)?,
            decode: crate::color::srgb8_to_linear_table(),
            linear: Vec::new(),
        })
    }
}

impl Sink for ExrSink {
    fn write(&mut self, f: &VideoFrame) -> Result<(), SourceError> {
        let path = self.dir.join(format!("frame_{:06}.exr", f.seq));
        self.linear.clear();
        let d = &self.decode;
        self.linear.extend(
            f.data
                .chunks_exact(3)
                .map(|c| [d[c[0] as usize], d[c[1] as usize], d[c[2] as usize]]),
        );
        crate::image_io::write_exr_layers(&path, f.width, f.height, &[("composite", &self.linear)])
            .map_err(|e| SourceError::Io {
                path,
                source: std::io::Error::other(e.why),
            })
    }
}

/// Raw RGB24 frames on standard output, for `ffplay -f rawvideo -pixel_format rgb24 -video_size WxH -`.
pub struct RawStdoutSink {
    out: std::io::BufWriter<std::io::Stdout>,
}

impl Default for RawStdoutSink {
    fn default() -> Self {
        Self {
            out: std::io::BufWriter::with_capacity(1 << 20, std::io::stdout()),
        }
    }
}

impl Sink for RawStdoutSink {
    fn write(&mut self, f: &VideoFrame) -> Result<(), SourceError> {
        self.out
            .write_all(&f.data)
            .and_then(|_| self.out.flush())
            .map_err(|e| SourceError::Io {
                path: PathBuf::from("<stdout>"),
                source: e,
            })
    }
}
