//! A V4L2 camera (cargo feature `v4l`), on the `v4l` crate's mmap stream.
//!
//! Each dequeued buffer is converted (YUYV or MJPEG → RGB8) straight into the pipeline's pooled
//! frame, so no view of a driver buffer outlives the `next()` call that returned it (STYLE 6).
//! Known pitfalls of `v4l` 0.14's mmap stream, and how this source avoids them:
//! - after a dequeue *timeout* the next call re-queues a buffer the kernel still owns (EINVAL): no
//!   timeout is ever set; `next()` blocks, on the camera's own thread;
//! - calling `start()` by hand leaves a single buffer queued (low frame rate): it is never called;
//!   the first `next()` queues every buffer and starts the stream;
//! - `next()` always blocks for a new frame: the pipeline's live policy drops stale frames
//!   downstream instead of polling here.
//!
//! A device that disappears (unplugged) is reopened with exponential backoff, up to
//! [`REOPEN_ATTEMPTS`] times; meanwhile the compositor carries on with the last lighting.

use super::{PixelFormat, mjpeg_to_rgb, yuyv_to_rgb};
use crate::stream::{CameraSource, SourceError, VideoFrame};
use std::time::{Duration, Instant};
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, FourCC};

/// `V4L2_CID_EXPOSURE_AUTO` (camera class base + 1).
const CID_EXPOSURE_AUTO: u32 = 0x009a_0901;
/// `V4L2_CID_EXPOSURE_ABSOLUTE` (camera class base + 2), in units of 100 µs.
const CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// `V4L2_EXPOSURE_MANUAL`.
const EXPOSURE_MANUAL: i64 = 1;
/// `V4L2_CID_AUTO_WHITE_BALANCE` (user class base + 12).
const CID_AUTO_WHITE_BALANCE: u32 = 0x0098_090c;

/// Attempts to reopen a device that went away.
pub const REOPEN_ATTEMPTS: u32 = 8;
/// Driver buffers.
const BUFFERS: u32 = 4;

/// A V4L2 capture device.
pub struct V4l2Camera {
    device: String,
    format: PixelFormat,
    size: (u32, u32),
    fps: f64,
    exposure_100us: Option<i64>,
    stream: Option<Stream<'static>>,
    seq: u64,
    start: Instant,
    scratch: Vec<u8>,
    /// The size the first connection negotiated: a reconnect must give the same.
    negotiated: Option<(u32, u32)>,
    /// Frames that failed to convert (a truncated MJPEG, say): dropped and counted.
    pub bad_frames: u64,
    /// Frames in a row that failed to convert (reset by a good one).
    bad_in_a_row: u32,
    /// What became of the camera's automatic exposure and white balance (a scene camera's are
    /// locked where the device allows it, so that the object keeps its relation to the scene).
    pub locked: String,
}

/// Frames in a row that may fail to convert before the source gives up (10 s at 30 fps): a stream
/// that never decodes is an error, not a silent loop.
pub const MAX_BAD_FRAMES_IN_A_ROW: u32 = 300;

fn bad_frames_warning(device: &str, bad: u64) -> Vec<String> {
    if bad == 0 {
        Vec::new()
    } else {
        vec![format!(
            "{device}: {bad} bad frames (failed to convert) were skipped"
        )]
    }
}

fn device_err(device: &str, why: impl std::fmt::Display) -> SourceError {
    SourceError::Device {
        device: device.to_string(),
        why: why.to_string(),
    }
}

impl V4l2Camera {
    /// Open `device` and negotiate the format, size and frame rate.
    ///
    /// # Errors
    /// [`SourceError::Device`] naming the device: missing, not a capture device, or refusing the format.
    pub fn open(
        device: &str,
        format: PixelFormat,
        width: u32,
        height: u32,
        fps: f64,
    ) -> Result<Self, SourceError> {
        Self::open_with_exposure(device, format, width, height, fps, None)
    }

    /// [`Self::open`] with a fixed manual exposure (units of 100 µs), as a light probe needs: auto
    /// exposure would change the radiometric scale from frame to frame.
    ///
    /// # Errors
    /// As [`Self::open`], and when the device refuses manual exposure.
    pub fn open_with_exposure(
        device: &str,
        format: PixelFormat,
        width: u32,
        height: u32,
        fps: f64,
        exposure_100us: Option<i64>,
    ) -> Result<Self, SourceError> {
        let mut cam = Self {
            device: device.to_string(),
            format,
            size: (width, height),
            fps,
            exposure_100us,
            stream: None,
            seq: 0,
            start: Instant::now(),
            scratch: Vec::new(),
            negotiated: None,
            bad_frames: 0,
            bad_in_a_row: 0,
            locked: String::new(),
        };
        cam.stream = Some(cam.connect()?);
        Ok(cam)
    }

    fn connect(&mut self) -> Result<Stream<'static>, SourceError> {
        let d = &self.device;
        let dev = Device::with_path(d).map_err(|e| device_err(d, format!("cannot open: {e}")))?;
        let mut fmt = dev
            .format()
            .map_err(|e| device_err(d, format!("not a capture device: {e}")))?;
        fmt.width = self.size.0;
        fmt.height = self.size.1;
        fmt.fourcc = FourCC::new(match self.format {
            PixelFormat::Yuyv => b"YUYV",
            PixelFormat::Mjpeg => b"MJPG",
        });
        let got = dev
            .set_format(&fmt)
            .map_err(|e| device_err(d, format!("set format: {e}")))?;
        if got.fourcc != fmt.fourcc {
            return Err(device_err(
                d,
                format!("does not offer {:?}, offers {}", self.format, got.fourcc),
            ));
        }
        if let Some(was) = self.negotiated
            && (got.width, got.height) != was
        {
            return Err(device_err(
                d,
                format!(
                    "came back at {}x{} but the stream runs at {}x{}; restart relight for the new size",
                    got.width, got.height, was.0, was.1
                ),
            ));
        }
        self.size = (got.width, got.height);
        self.negotiated = Some(self.size);
        let params = v4l::video::capture::Parameters::with_fps(self.fps.round().max(1.0) as u32);
        let _ = dev.set_params(&params);
        let set = |id, v| {
            dev.set_control(v4l::control::Control {
                id,
                value: v4l::control::Value::Integer(v),
            })
        };
        if self.exposure_100us.is_none() {
            // A scene camera: hold its exposure and white balance where they are now.
            let exposure = set(CID_EXPOSURE_AUTO, EXPOSURE_MANUAL);
            let balance = set(CID_AUTO_WHITE_BALANCE, 0);
            let both = exposure.is_ok() && balance.is_ok();
            self.locked = match (&exposure, &balance) {
                (Ok(()), Ok(())) => "auto exposure and auto white balance locked".into(),
                _ => format!(
                    "auto exposure {}, auto white balance {}: set [run] camera_gain = \"track\" \
                     if it adjusts itself",
                    exposure
                        .as_ref()
                        .map_or_else(|e| format!("not locked ({e})"), |_| "locked".into()),
                    balance
                        .as_ref()
                        .map_or_else(|e| format!("not locked ({e})"), |_| "locked".into()),
                ),
            };
            if both {
                tracing::info!(device = %d, "{}", self.locked);
            } else {
                tracing::warn!(device = %d, "{}", self.locked);
            }
        }
        if let Some(e) = self.exposure_100us {
            set(CID_EXPOSURE_AUTO, EXPOSURE_MANUAL)
                .and_then(|_| set(CID_EXPOSURE_ABSOLUTE, e))
                .map_err(|err| {
                    device_err(d, format!("cannot fix the exposure at {e} x 100 us: {err}"))
                })?;
        }
        Stream::with_buffers(&dev, Type::VideoCapture, BUFFERS)
            .map_err(|e| device_err(d, format!("mmap stream: {e}")))
    }

    fn reconnect(&mut self) -> Result<(), SourceError> {
        let mut wait = Duration::from_millis(100);
        let mut last = None;
        for _ in 0..REOPEN_ATTEMPTS {
            std::thread::sleep(wait);
            match self.connect() {
                Ok(s) => {
                    self.stream = Some(s);
                    return Ok(());
                }
                Err(e) => last = Some(e),
            }
            wait = (wait * 2).min(Duration::from_secs(5));
        }
        Err(last.unwrap_or_else(|| device_err(&self.device, "gone")))
    }
}

impl CameraSource for V4l2Camera {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn describe(&self) -> String {
        format!(
            "V4L2 {} ({}x{} at {} fps; {})",
            self.device, self.size.0, self.size.1, self.fps, self.locked
        )
    }

    fn warnings(&self) -> Vec<String> {
        bad_frames_warning(&self.device, self.bad_frames)
    }

    fn next(&mut self, frame: &mut VideoFrame) -> Result<bool, SourceError> {
        loop {
            let Some(stream) = self.stream.as_mut() else {
                self.reconnect()?;
                continue;
            };
            let (buf, meta) = match stream.next() {
                Ok(x) => x,
                Err(e) => {
                    tracing::warn!(device = %self.device, error = %e, "camera lost; reopening");
                    self.stream = None;
                    continue;
                }
            };
            let used = &buf[..(meta.bytesused as usize).min(buf.len())];
            let (w, h) = self.size;
            // Convert before the buffer goes back to the driver (at the next `next()`).
            let ok = match self.format {
                PixelFormat::Yuyv => yuyv_to_rgb(used, w, h, &mut self.scratch),
                PixelFormat::Mjpeg => mjpeg_to_rgb(used, w, h, &mut self.scratch),
            };
            if let Err(e) = ok {
                self.bad_frames += 1;
                self.bad_in_a_row += 1;
                if self.bad_in_a_row >= MAX_BAD_FRAMES_IN_A_ROW {
                    return Err(device_err(
                        &self.device,
                        format!(
                            "{} frames in a row failed to convert from {:?} (last: {e})",
                            self.bad_in_a_row, self.format
                        ),
                    ));
                }
                continue;
            }
            self.bad_in_a_row = 0;
            if frame.data.len() != self.scratch.len() {
                return Err(device_err(
                    &self.device,
                    format!(
                        "a converted frame of {} bytes does not fit the pipeline's {}",
                        self.scratch.len(),
                        frame.data.len()
                    ),
                ));
            }
            frame.data.copy_from_slice(&self.scratch);
            frame.seq = self.seq;
            frame.timestamp_ns = self.start.elapsed().as_nanos() as u64;
            frame.captured = Instant::now();
            self.seq += 1;
            return Ok(true);
        }
    }
}

/// A V4L2 device as a light probe: 8-bit sRGB frames at a fixed exposure, or cycling through a
/// bracket of manual exposures (paper §2.1; [`super::bracket::BracketedProbe`] merges them).
pub struct V4l2Probe {
    camera: V4l2Camera,
    frame: VideoFrame,
    /// The bracket's exposures, units of 100 µs, set in turn before each delivered frame.
    cycle: Vec<i64>,
    /// Frames dropped after each change of exposure, while the sensor's pipeline still delivers
    /// frames exposed at the old setting.
    settle_frames: u32,
    /// A second handle on the device for its controls while it streams.
    control: Option<Device>,
    next_exposure: usize,
}

impl V4l2Probe {
    /// Open the probe camera.
    ///
    /// # Errors
    /// As [`V4l2Camera::open_with_exposure`].
    pub fn open(
        device: &str,
        format: PixelFormat,
        width: u32,
        height: u32,
        fps: f64,
        exposure_100us: Option<i64>,
    ) -> Result<Self, SourceError> {
        let camera =
            V4l2Camera::open_with_exposure(device, format, width, height, fps, exposure_100us)?;
        let (w, h) = camera.size;
        Ok(Self {
            camera,
            frame: VideoFrame::new(w, h),
            cycle: Vec::new(),
            settle_frames: 0,
            control: None,
            next_exposure: 0,
        })
    }

    /// Open the probe camera cycling through `exposures_100us` (manual exposure, units of
    /// 100 µs), dropping `settle_frames` frames after each change.
    ///
    /// # Errors
    /// As [`Self::open`], and when the device refuses a manual exposure of the bracket.
    pub fn open_bracketed(
        device: &str,
        format: PixelFormat,
        width: u32,
        height: u32,
        fps: f64,
        exposures_100us: &[i64],
        settle_frames: u32,
    ) -> Result<Self, SourceError> {
        let first = exposures_100us.first().copied();
        let mut probe = Self::open(device, format, width, height, fps, first)?;
        probe.control = Some(
            Device::with_path(device)
                .map_err(|e| device_err(device, format!("cannot open for its controls: {e}")))?,
        );
        probe.cycle = exposures_100us.to_vec();
        probe.settle_frames = settle_frames;
        Ok(probe)
    }

    /// Set the next exposure of the cycle and let the sensor settle on it.
    fn advance_exposure(&mut self) -> Result<bool, SourceError> {
        let Some(dev) = &self.control else {
            return Ok(true);
        };
        let e = self.cycle[self.next_exposure % self.cycle.len()];
        self.next_exposure += 1;
        dev.set_control(v4l::control::Control {
            id: CID_EXPOSURE_ABSOLUTE,
            value: v4l::control::Value::Integer(e),
        })
        .map_err(|err| {
            device_err(
                &self.camera.device,
                format!("cannot set the bracket's exposure {e} x 100 us: {err}"),
            )
        })?;
        for _ in 0..self.settle_frames {
            if !self.camera.next(&mut self.frame)? {
                return Ok(false);
            }
        }
        Ok(true)
    }
}

impl crate::stream::ProbeSource for V4l2Probe {
    fn size(&self) -> (u32, u32) {
        self.camera.size
    }

    fn warnings(&self) -> Vec<String> {
        bad_frames_warning(&self.camera.device, self.camera.bad_frames)
    }

    fn next(&mut self, img: &mut crate::stream::ProbeImage) -> Result<bool, SourceError> {
        if !self.advance_exposure()? || !self.camera.next(&mut self.frame)? {
            return Ok(false);
        }
        let mut bytes =
            match std::mem::replace(&mut img.data, crate::stream::ProbeData::Srgb8(Vec::new())) {
                crate::stream::ProbeData::Srgb8(v) => v,
                crate::stream::ProbeData::Linear(_) => Vec::new(),
            };
        bytes.clear();
        bytes.extend_from_slice(&self.frame.data);
        img.data = crate::stream::ProbeData::Srgb8(bytes);
        (img.seq, img.timestamp_ns, img.captured) =
            (self.frame.seq, self.frame.timestamp_ns, self.frame.captured);
        Ok(true)
    }
}

/// A V4L2 output device (v4l2loopback): composited frames become a camera other programs can open.
/// Frames are written as RGB24 with `write()`, which v4l2loopback accepts.
pub struct V4l2Output {
    device: String,
    file: std::fs::File,
}

impl V4l2Output {
    /// Open `device` and set its format to `width × height` RGB24.
    ///
    /// # Errors
    /// [`SourceError::Device`] naming the device.
    pub fn open(device: &str, width: u32, height: u32) -> Result<Self, SourceError> {
        use v4l::video::Output;
        let dev = Device::with_path(device)
            .map_err(|e| device_err(device, format!("cannot open: {e}")))?;
        let mut fmt = Output::format(&dev)
            .map_err(|e| device_err(device, format!("not an output device: {e}")))?;
        fmt.width = width;
        fmt.height = height;
        fmt.fourcc = FourCC::new(b"RGB3");
        Output::set_format(&dev, &fmt)
            .map_err(|e| device_err(device, format!("set format: {e}")))?;
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(device)
            .map_err(|e| device_err(device, format!("cannot open for writing: {e}")))?;
        Ok(Self {
            device: device.to_string(),
            file,
        })
    }
}

impl crate::stream::Sink for V4l2Output {
    fn write(&mut self, f: &VideoFrame) -> Result<(), SourceError> {
        use std::io::Write;
        self.file
            .write_all(&f.data)
            .map_err(|e| device_err(&self.device, format!("write: {e}")))
    }
}
