//! The streaming pipeline: sources, stages on threads, sinks, policies, and what a run measured.
//! See [`run`] for the shape; `docs/pipeline.md` for the pipeline file's `[run]` section.

mod frames;
mod link;
mod recording;
mod report;
mod run;
mod sinks;
mod synthetic;

pub use frames::{ProbeData, ProbeImage, VideoFrame};
pub use link::{Receiver, Sender, link};
pub use recording::{
    MAGIC as RECORDING_MAGIC, Pace, Recorder, ReplayCamera, ReplayProbe, StreamReader,
};
pub use report::{Dropped, Memory, Percentiles, RunReport, Window, rss_kib};
pub use run::{Lighting, Limits, Method, run};
pub use sinks::{ExrSink, NullSink, PngSink, RawStdoutSink, Sink};
pub use synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe, sleep_until};

use serde::{Deserialize, Serialize};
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

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A source or sink failed.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A probe frame did not fit its calibration.
    #[error(transparent)]
    Probe(#[from] crate::probe::ProbeError),
    /// A camera frame did not fit the bundle.
    #[error(transparent)]
    Composite(#[from] crate::composite::CompositeError),
    /// A stage's thread panicked (a bug): the run stopped.
    #[error("the {stage} stage panicked: {message}")]
    StagePanic {
        /// `camera source`, `probe source`, `lighting`, `compositor` or `sink`.
        stage: &'static str,
        /// The panic's message.
        message: String,
    },
}

/// How stages keep up with each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// Bounded latency: drop the oldest frames when a stage falls behind.
    #[default]
    Live,
    /// Every frame, in order, deterministic.
    Lossless,
}

/// Where camera frames come from (`[run.camera]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum CameraSpec {
    /// The demo's synthetic day.
    Synthetic {
        /// Frames per second.
        #[serde(default = "default_fps")]
        fps: f64,
    },
    /// A recording made by `relight record`.
    Replay {
        /// The recording's directory (relative to the pipeline file).
        path: PathBuf,
        /// `timestamps` or `fast`.
        #[serde(default)]
        pace: Pace,
        /// Start over at the end.
        #[serde(default, rename = "loop")]
        looped: bool,
    },
    /// A V4L2 device (cargo feature `v4l`).
    V4l2 {
        /// The device, e.g. `/dev/video0`.
        device: String,
        /// `yuyv` or `mjpeg`.
        #[serde(default)]
        format: crate::io::PixelFormat,
        /// Width asked for.
        #[serde(default = "default_width")]
        width: u32,
        /// Height asked for.
        #[serde(default = "default_height")]
        height: u32,
        /// Frame rate asked for.
        #[serde(default = "default_fps")]
        fps: f64,
    },
}

fn default_fps() -> f64 {
    30.0
}
fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec::Synthetic { fps: default_fps() }
    }
}

/// Where probe frames come from (`[run.probe]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum ProbeSpec {
    /// The demo's synthetic day.
    Synthetic {
        /// Frames per second.
        #[serde(default = "default_probe_fps")]
        fps: f64,
    },
    /// A recording made by `relight record`.
    Replay {
        /// The recording's directory (relative to the pipeline file).
        path: PathBuf,
        /// `timestamps` or `fast`.
        #[serde(default)]
        pace: Pace,
        /// Start over at the end.
        #[serde(default, rename = "loop")]
        looped: bool,
    },
    /// A V4L2 fisheye camera (cargo feature `v4l`) at a fixed exposure.
    V4l2 {
        /// The device, e.g. `/dev/video2`.
        device: String,
        /// `yuyv` or `mjpeg`.
        #[serde(default)]
        format: crate::io::PixelFormat,
        /// Width asked for (must match the probe calibration).
        width: u32,
        /// Height asked for.
        height: u32,
        /// Frame rate asked for.
        #[serde(default = "default_probe_fps")]
        fps: f64,
        /// Manual exposure, units of 100 µs; absent leaves the camera's setting.
        #[serde(default)]
        exposure_100us: Option<i64>,
    },
}

fn default_probe_fps() -> f64 {
    10.0
}

impl Default for ProbeSpec {
    fn default() -> Self {
        ProbeSpec::Synthetic {
            fps: default_probe_fps(),
        }
    }
}

/// Where composited frames go (`[run.sink]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum SinkSpec {
    /// Nowhere (benchmarks).
    #[default]
    Null,
    /// A PNG sequence.
    Png {
        /// Directory (relative to the current directory).
        dir: PathBuf,
    },
    /// A linear OpenEXR sequence.
    Exr {
        /// Directory (relative to the current directory).
        dir: PathBuf,
    },
    /// Raw RGB24 on standard output.
    RawStdout,
    /// A V4L2 output device such as v4l2loopback (cargo feature `v4l`).
    V4l2 {
        /// The device, e.g. `/dev/video10`.
        device: String,
    },
}

/// The `[run]` section of a pipeline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// `live` or `lossless`.
    #[serde(default)]
    pub policy: Policy,
    /// Camera source.
    #[serde(default)]
    pub camera: CameraSpec,
    /// Probe source.
    #[serde(default)]
    pub probe: ProbeSpec,
    /// Sink.
    #[serde(default)]
    pub sink: SinkSpec,
    /// Probe calibration file (relative to the pipeline file); default the demo probe.
    #[serde(default)]
    pub probe_calib: Option<PathBuf>,
    /// Pruning rule of a flat bundle; default an error budget of 1 %.
    #[serde(default = "default_pruning")]
    pub pruning: crate::prune::Pruning,
    /// Budget of the cut of a nested bundle (`[bake] fine_split`): `{ frames = 400 }` (the default
    /// when absent) or `{ max-error = 0.01 }`. An error with a flat bundle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cut: Option<crate::light::CutBudget>,
    /// Frames in flight per ring.
    #[serde(default = "default_ring")]
    pub ring: usize,
    /// Seconds of the synthetic day.
    #[serde(default = "default_period")]
    pub day_period_s: f64,
}

fn default_pruning() -> crate::prune::Pruning {
    crate::prune::Pruning::ErrorBudget { max_error: 0.01 }
}
fn default_ring() -> usize {
    2
}
fn default_period() -> f64 {
    20.0
}

impl Default for RunSpec {
    fn default() -> Self {
        Self {
            policy: Policy::default(),
            camera: CameraSpec::default(),
            probe: ProbeSpec::default(),
            sink: SinkSpec::default(),
            probe_calib: None,
            pruning: default_pruning(),
            cut: None,
            ring: default_ring(),
            day_period_s: default_period(),
        }
    }
}
