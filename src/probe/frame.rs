//! Probe frames as they arrive: 8-bit sRGB or linear float RGB (from an HDR capture or an EXR).

use super::ProbeError;

/// A probe frame, row-major interleaved RGB.
#[derive(Debug, Clone, Copy)]
pub enum ProbeFrame<'a> {
    /// 8-bit sRGB-encoded values.
    Srgb8 {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// `3·width·height` bytes.
        data: &'a [u8],
    },
    /// Linear radiance.
    Linear {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// `3·width·height` values.
        data: &'a [f32],
    },
}

impl ProbeFrame<'_> {
    /// Check the frame against a calibrated size.
    ///
    /// # Errors
    /// [`ProbeError`] naming both sizes.
    pub fn check(&self, width: u32, height: u32) -> Result<(), ProbeError> {
        let (w, h, len) = match self {
            ProbeFrame::Srgb8 {
                width,
                height,
                data,
            } => (*width, *height, data.len()),
            ProbeFrame::Linear {
                width,
                height,
                data,
            } => (*width, *height, data.len()),
        };
        if (w, h) != (width, height) {
            return Err(ProbeError::WrongSize {
                width,
                height,
                got_width: w,
                got_height: h,
            });
        }
        let expected = 3 * w as usize * h as usize;
        if len < expected {
            return Err(ProbeError::BadBuffer {
                width: w,
                height: h,
                expected,
                got: len,
            });
        }
        Ok(())
    }
}
