//! Streams of frames: the frame types that move between stages, the traits of sources and sinks,
//! and their errors. The bottom of the runtime: `io` (devices) and `pipeline` (stages) both build
//! on it, and it depends on neither.

mod frames;
mod pace;

pub use frames::{ProbeData, ProbeImage, VideoFrame};
pub use pace::{Pace, Pacer, StreamClock, sleep_until};

use std::path::PathBuf;

/// A source of camera frames.
pub trait CameraSource: Send {
    /// Frame size.
    fn size(&self) -> (u32, u32);
    /// Fill `frame` (of [`Self::size`]) with the next frame, waiting for it; `Ok(false)` at the end.
    ///
    /// # Errors
    /// [`SourceError`] naming the device or file.
    fn next(&mut self, frame: &mut VideoFrame) -> Result<bool, SourceError>;

    /// What went wrong without stopping the stream (a recording that ends in a partial record,
    /// frames that failed to convert), for the run report's `warnings`. Asked once, after the run.
    fn warnings(&self) -> Vec<String> {
        Vec::new()
    }

    /// What the frames come from, for the run report (a file or device, its size and rate).
    fn describe(&self) -> String {
        let (w, h) = self.size();
        format!("{w}x{h} frames")
    }
}

/// A source of light-probe frames.
pub trait ProbeSource: Send {
    /// Frame size.
    fn size(&self) -> (u32, u32);
    /// Fill `img` with the next frame; `Ok(false)` at the end.
    ///
    /// # Errors
    /// [`SourceError`] naming the device or file.
    fn next(&mut self, img: &mut ProbeImage) -> Result<bool, SourceError>;

    /// As [`CameraSource::warnings`].
    fn warnings(&self) -> Vec<String> {
        Vec::new()
    }

    /// As [`CameraSource::describe`].
    fn describe(&self) -> String {
        let (w, h) = self.size();
        format!("{w}x{h} frames")
    }
}

/// Errors of sources and sinks.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// A file or device could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or device.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file is not what it should be.
    #[error("{path}: {why}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// A device is missing or refused a setting.
    #[error("camera {device}: {why}")]
    Device {
        /// The device.
        device: String,
        /// What happened.
        why: String,
    },
}

/// A consumer of composited frames.
pub trait Sink: Send {
    /// Take one frame.
    ///
    /// # Errors
    /// An I/O error naming the destination.
    fn write(&mut self, frame: &VideoFrame) -> Result<(), SourceError>;

    /// The stream has ended: flush and close (an encoder's exit status checked). Called once,
    /// after the last frame, when the run ends without error.
    ///
    /// # Errors
    /// An I/O error naming the destination.
    fn finish(&mut self) -> Result<(), SourceError> {
        Ok(())
    }
}
