//! Camera pixel formats → packed RGB8.
//!
//! YUYV (YUY2) is 4:2:2 with BT.601 limited-range coefficients, as UVC webcams send it:
//! `R = 1.164(Y−16) + 1.596(V−128)`, `G = 1.164(Y−16) − 0.392(U−128) − 0.813(V−128)`,
//! `B = 1.164(Y−16) + 2.017(U−128)`. MJPEG frames are JPEG images, decoded by the `image` crate.

use serde::{Deserialize, Serialize};

/// Pixel formats a camera may deliver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PixelFormat {
    /// Packed 4:2:2 `Y0 U Y1 V`.
    #[default]
    Yuyv,
    /// Motion JPEG: each frame a JPEG.
    Mjpeg,
}

/// A frame that cannot be converted.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConvertError {
    /// The buffer is not the size the format needs.
    #[error("YUYV frame of {got} bytes, {width}x{height} needs {expected}")]
    Size {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Bytes needed.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// A JPEG that does not decode (truncated, corrupt) or has the wrong size.
    #[error("MJPEG frame: {0}")]
    Jpeg(String),
}

fn clamp8(v: f32) -> u8 {
    v.round().clamp(0.0, 255.0) as u8
}

/// Convert a YUYV frame to RGB8 in `out` (resized to `3·w·h`).
///
/// # Errors
/// [`ConvertError::Size`] if `yuyv` is not `2·w·h` bytes or the width is odd.
pub fn yuyv_to_rgb(
    yuyv: &[u8],
    width: u32,
    height: u32,
    out: &mut Vec<u8>,
) -> Result<(), ConvertError> {
    let expected = 2 * width as usize * height as usize;
    if yuyv.len() != expected || !width.is_multiple_of(2) {
        return Err(ConvertError::Size {
            width,
            height,
            expected,
            got: yuyv.len(),
        });
    }
    out.resize(3 * width as usize * height as usize, 0);
    for (src, dst) in yuyv.chunks_exact(4).zip(out.chunks_exact_mut(6)) {
        let (u, v) = (f32::from(src[1]) - 128.0, f32::from(src[3]) - 128.0);
        for (k, y) in [src[0], src[2]].into_iter().enumerate() {
            let y = 1.164 * (f32::from(y) - 16.0);
            dst[3 * k] = clamp8(y + 1.596 * v);
            dst[3 * k + 1] = clamp8(y - 0.392 * u - 0.813 * v);
            dst[3 * k + 2] = clamp8(y + 2.017 * u);
        }
    }
    Ok(())
}

/// Decode an MJPEG frame to RGB8 in `out`, checking its size.
///
/// # Errors
/// [`ConvertError::Jpeg`] for a truncated or corrupt JPEG, or one of another size.
pub fn mjpeg_to_rgb(
    jpeg: &[u8],
    width: u32,
    height: u32,
    out: &mut Vec<u8>,
) -> Result<(), ConvertError> {
    let img = image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg)
        .map_err(|e| ConvertError::Jpeg(e.to_string()))?
        .to_rgb8();
    if img.dimensions() != (width, height) {
        return Err(ConvertError::Jpeg(format!(
            "decoded {}x{}, expected {width}x{height}",
            img.width(),
            img.height()
        )));
    }
    out.clear();
    out.extend_from_slice(img.as_raw());
    Ok(())
}
