//! Camera I/O: pixel formats and their conversion to RGB; the V4L2 source (cargo feature `v4l`).

mod convert;
#[cfg(feature = "v4l")]
mod v4l2;

pub use convert::{ConvertError, PixelFormat, mjpeg_to_rgb, yuyv_to_rgb};
#[cfg(feature = "v4l")]
pub use v4l2::V4l2Camera;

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
) -> Result<Box<dyn crate::pipeline::CameraSource>, crate::pipeline::SourceError> {
    #[cfg(feature = "v4l")]
    {
        Ok(Box::new(V4l2Camera::open(
            device, format, width, height, fps,
        )?))
    }
    #[cfg(not(feature = "v4l"))]
    {
        let _ = (format, width, height, fps);
        Err(crate::pipeline::SourceError::Device {
            device: device.to_string(),
            why: "this relight was built without V4L2 support; rebuild with `--features v4l` \
                  (needs libclang-dev)"
                .into(),
        })
    }
}
