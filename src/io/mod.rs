//! Camera I/O: pixel formats and their conversion to RGB; the V4L2 source (cargo feature `v4l`);
//! footage from video files (through ffmpeg) and image sequences, and video files out.

pub mod bracket;
mod convert;
pub mod ffmpeg;
mod footage;
pub mod images;
#[cfg(feature = "v4l")]
mod v4l2;

pub use convert::{ConvertError, PixelFormat, mjpeg_to_rgb, yuyv_to_rgb};
pub use ffmpeg::{VideoInfo, VideoQuality, probe_video};
pub use footage::{ImagesCamera, ImagesProbe, VideoCamera, VideoProbe, VideoSink};
#[cfg(feature = "v4l")]
pub use v4l2::{V4l2Camera, V4l2Output, V4l2Probe};

/// Open a V4L2 camera.
///
/// # Errors
/// Without the `v4l` feature, always: the message says how to build with it. With it, a clear error
/// naming the device when it is missing or refuses the format.
pub fn open_v4l2(
    device: &str,
    format: PixelFormat,
    width: u32,
    height: u32,
    fps: f64,
) -> Result<Box<dyn crate::stream::CameraSource>, crate::stream::SourceError> {
    #[cfg(feature = "v4l")]
    {
        Ok(Box::new(V4l2Camera::open(
            device, format, width, height, fps,
        )?))
    }
    #[cfg(not(feature = "v4l"))]
    {
        let _ = (format, width, height, fps);
        Err(no_v4l(device))
    }
}

/// Open a V4L2 light probe at a fixed exposure (units of 100 µs).
///
/// # Errors
/// As [`open_v4l2`].
pub fn open_v4l2_probe(
    device: &str,
    format: PixelFormat,
    width: u32,
    height: u32,
    fps: f64,
    exposure_100us: Option<i64>,
) -> Result<Box<dyn crate::stream::ProbeSource>, crate::stream::SourceError> {
    #[cfg(feature = "v4l")]
    {
        Ok(Box::new(V4l2Probe::open(
            device,
            format,
            width,
            height,
            fps,
            exposure_100us,
        )?))
    }
    #[cfg(not(feature = "v4l"))]
    {
        let _ = (format, width, height, fps, exposure_100us);
        Err(no_v4l(device))
    }
}

/// Open a V4L2 light probe cycling through a bracket of manual exposures (units of 100 µs),
/// dropping `settle_frames` frames after each change; its frames are merged by
/// [`bracket::BracketedProbe`].
///
/// # Errors
/// As [`open_v4l2`], and when the device refuses manual exposure.
pub fn open_v4l2_bracketed_probe(
    device: &str,
    format: PixelFormat,
    (width, height): (u32, u32),
    fps: f64,
    exposures_100us: &[i64],
    settle_frames: u32,
) -> Result<Box<dyn crate::stream::ProbeSource>, crate::stream::SourceError> {
    #[cfg(feature = "v4l")]
    {
        Ok(Box::new(V4l2Probe::open_bracketed(
            device,
            format,
            width,
            height,
            fps,
            exposures_100us,
            settle_frames,
        )?))
    }
    #[cfg(not(feature = "v4l"))]
    {
        let _ = (format, width, height, fps, exposures_100us, settle_frames);
        Err(no_v4l(device))
    }
}

/// Open a V4L2 output device (v4l2loopback) for `width × height` RGB24 frames.
///
/// # Errors
/// As [`open_v4l2`].
pub fn open_v4l2_output(
    device: &str,
    width: u32,
    height: u32,
) -> Result<Box<dyn crate::stream::Sink>, crate::stream::SourceError> {
    #[cfg(feature = "v4l")]
    {
        Ok(Box::new(V4l2Output::open(device, width, height)?))
    }
    #[cfg(not(feature = "v4l"))]
    {
        let _ = (width, height);
        Err(no_v4l(device))
    }
}

#[cfg(not(feature = "v4l"))]
fn no_v4l(device: &str) -> crate::stream::SourceError {
    crate::stream::SourceError::Device {
        device: device.to_string(),
        why: "this relight was built without V4L2 support; rebuild with `--features v4l` (needs libclang-dev)".into(),
    }
}
