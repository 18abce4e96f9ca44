//! Footage as the pipeline's sources and sink: video files and image sequences as camera and
//! probe sources ([`VideoCamera`], [`VideoProbe`], [`ImagesCamera`], [`ImagesProbe`]) and a video
//! file as a sink ([`VideoSink`]). The decoding is [`super::ffmpeg`]'s and [`super::images`]'s.

use super::ffmpeg::{VideoEncoder, VideoQuality, VideoStream};
use super::images::{ImageSequence, Pixels};
use crate::stream::{
    CameraSource, Pace, ProbeData, ProbeImage, ProbeSource, Sink, SourceError, VideoFrame,
};
use std::path::Path;
use std::time::Instant;

/// Camera frames from a video file.
pub struct VideoCamera(VideoStream);

impl VideoCamera {
    /// Open `path` ([`VideoStream::open`]).
    ///
    /// # Errors
    /// [`SourceError`] naming the file.
    pub fn open(path: &Path, pace: Pace, looped: bool) -> Result<Self, SourceError> {
        Ok(Self(VideoStream::open(path, pace, looped)?))
    }
}

impl CameraSource for VideoCamera {
    fn size(&self) -> (u32, u32) {
        self.0.size()
    }

    fn next(&mut self, frame: &mut VideoFrame) -> Result<bool, SourceError> {
        let Some(ts) = self.0.next(&mut frame.data)? else {
            return Ok(false);
        };
        frame.seq = self.0.seq - 1;
        frame.timestamp_ns = ts;
        frame.captured = Instant::now();
        Ok(true)
    }

    fn warnings(&self) -> Vec<String> {
        self.0.warnings()
    }

    fn describe(&self) -> String {
        self.0.describe()
    }
}

/// Probe frames from a video file (8-bit sRGB, as the probe calibration's radiometry reads them).
pub struct VideoProbe(VideoStream);

impl VideoProbe {
    /// Open `path` ([`VideoStream::open`]).
    ///
    /// # Errors
    /// [`SourceError`] naming the file.
    pub fn open(path: &Path, pace: Pace, looped: bool) -> Result<Self, SourceError> {
        Ok(Self(VideoStream::open(path, pace, looped)?))
    }
}

impl ProbeSource for VideoProbe {
    fn size(&self) -> (u32, u32) {
        self.0.size()
    }

    fn next(&mut self, img: &mut ProbeImage) -> Result<bool, SourceError> {
        let n = 3 * img.width as usize * img.height as usize;
        let mut bytes = match std::mem::replace(&mut img.data, ProbeData::Srgb8(Vec::new())) {
            ProbeData::Srgb8(v) => v,
            ProbeData::Linear(_) => Vec::new(),
        };
        bytes.resize(n, 0);
        let next = self.0.next(&mut bytes);
        img.data = ProbeData::Srgb8(bytes);
        let Some(ts) = next? else {
            return Ok(false);
        };
        img.seq = self.0.seq - 1;
        img.timestamp_ns = ts;
        img.captured = Instant::now();
        Ok(true)
    }

    fn warnings(&self) -> Vec<String> {
        self.0.warnings()
    }

    fn describe(&self) -> String {
        self.0.describe()
    }
}

/// Camera frames from an image sequence (EXR frames encoded to sRGB by the exact table encoder).
pub struct ImagesCamera {
    seq: ImageSequence,
    encoder: crate::color::Srgb8Encoder,
}

impl ImagesCamera {
    /// Open the sequence ([`ImageSequence::open`]).
    ///
    /// # Errors
    /// [`SourceError`] naming the directory, sidecar or frame.
    pub fn open(
        path: &Path,
        fps: f64,
        timestamps: Option<&Path>,
        pace: Pace,
        looped: bool,
    ) -> Result<Self, SourceError> {
        Ok(Self {
            seq: ImageSequence::open(path, fps, timestamps, pace, looped)?,
            encoder: crate::color::Srgb8Encoder::default(),
        })
    }
}

impl CameraSource for ImagesCamera {
    fn size(&self) -> (u32, u32) {
        self.seq.size()
    }

    fn next(&mut self, frame: &mut VideoFrame) -> Result<bool, SourceError> {
        let Some((ts, px)) = self.seq.next_frame()? else {
            return Ok(false);
        };
        match px {
            Pixels::Srgb8(v) => frame.data.copy_from_slice(&v),
            Pixels::Linear(v) => {
                for (o, x) in frame.data.iter_mut().zip(&v) {
                    *o = self.encoder.encode(*x);
                }
            }
        }
        frame.seq = self.seq.seq - 1;
        frame.timestamp_ns = ts;
        frame.captured = Instant::now();
        Ok(true)
    }

    fn warnings(&self) -> Vec<String> {
        self.seq.warnings()
    }

    fn describe(&self) -> String {
        self.seq.describe()
    }
}

/// Probe frames from an image sequence: PNG and JPEG as sRGB, EXR as linear radiance.
pub struct ImagesProbe(ImageSequence);

impl ImagesProbe {
    /// Open the sequence ([`ImageSequence::open`]).
    ///
    /// # Errors
    /// [`SourceError`] naming the directory, sidecar or frame.
    pub fn open(
        path: &Path,
        fps: f64,
        timestamps: Option<&Path>,
        pace: Pace,
        looped: bool,
    ) -> Result<Self, SourceError> {
        Ok(Self(ImageSequence::open(
            path, fps, timestamps, pace, looped,
        )?))
    }
}

impl ProbeSource for ImagesProbe {
    fn size(&self) -> (u32, u32) {
        self.0.size()
    }

    fn next(&mut self, img: &mut ProbeImage) -> Result<bool, SourceError> {
        let Some((ts, px)) = self.0.next_frame()? else {
            return Ok(false);
        };
        img.data = match px {
            Pixels::Srgb8(v) => ProbeData::Srgb8(v),
            Pixels::Linear(v) => ProbeData::Linear(v),
        };
        img.seq = self.0.seq - 1;
        img.timestamp_ns = ts;
        img.captured = Instant::now();
        Ok(true)
    }

    fn warnings(&self) -> Vec<String> {
        self.0.warnings()
    }

    fn describe(&self) -> String {
        self.0.describe()
    }
}

/// Composites encoded into a video file.
pub struct VideoSink(VideoEncoder);

impl VideoSink {
    /// Encode `size` frames at `fps` into `path` ([`VideoEncoder::create`]).
    ///
    /// # Errors
    /// [`SourceError`] naming the file.
    pub fn create(
        path: &Path,
        size: (u32, u32),
        fps: f64,
        quality: &VideoQuality,
    ) -> Result<Self, SourceError> {
        Ok(Self(VideoEncoder::create(
            path, size.0, size.1, fps, quality,
        )?))
    }
}

impl Sink for VideoSink {
    fn write(&mut self, frame: &VideoFrame) -> Result<(), SourceError> {
        self.0.write(&frame.data)
    }

    fn finish(&mut self) -> Result<(), SourceError> {
        self.0.finish()
    }
}
