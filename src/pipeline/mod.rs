//! The streaming pipeline: sources, stages on threads, sinks, policies, and what a run measured.
//! See [`run`] for the shape; `docs/pipeline.md` for the pipeline file's `[run]` section.

pub mod flicker;
mod link;
mod mode;
pub mod priority;
mod recording;
mod report;
mod run;
mod shared;
mod sinks;
mod stages;
mod update;

pub use crate::stream::{
    CameraSource, Pace, ProbeData, ProbeImage, ProbeSource, Sink, SourceError, VideoFrame,
};
pub use link::{Receiver, Sender, link};
pub use mode::{
    BackendFrom, BlendChoice, HARMONICS_ON_GPU, LightChoice, ObjectChoice, RunMode, TRACK_ON_GPU,
};
pub use recording::{MAGIC as RECORDING_MAGIC, Recorder, ReplayCamera, ReplayProbe, StreamReader};
pub use report::{CameraGain, Dropped, Memory, Percentiles, RunReport, Window, rss_kib};
pub use run::run;
pub use shared::Limits;
pub use sinks::{ExrSink, NullSink, PngSink, RawStdoutSink};
pub use update::{Blend, LightInput, Lighting, Method, Object, SunLink, UpdateState};

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
    /// The GPU path failed.
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    /// A stage's thread panicked (a bug): the run stopped.
    #[error("the {stage} stage panicked: {message}")]
    StagePanic {
        /// `camera source`, `probe source`, `lighting`, `sun`, `compositor` or `sink`.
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
        /// Sensor noise, a multiple of the stated sensor's (shot noise 1 % of full scale at
        /// full scale, read noise 0.05 %: about 1.2 codes at mid-grey), new every frame; 0 turns
        /// it off.
        #[serde(default = "default_noise")]
        noise: f32,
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
    /// A video file, any that ffmpeg reads (decoded by an `ffmpeg` subprocess; Debian's
    /// `ffmpeg` package): every frame in order, at its own presentation time.
    Video {
        /// The file (relative to the pipeline file).
        path: PathBuf,
        /// `timestamps` (the file's own times, as live) or `fast`.
        #[serde(default)]
        pace: Pace,
        /// Start over at the end.
        #[serde(default, rename = "loop")]
        looped: bool,
    },
    /// An image sequence: a directory of PNG, JPEG or EXR frames, or a glob of them
    /// (`frames/*.png`), in the natural order of their names.
    Images {
        /// The directory or glob (relative to the pipeline file).
        path: PathBuf,
        /// Frames per second, when there is no `timestamps` file.
        #[serde(default = "default_fps")]
        fps: f64,
        /// A sidecar of one time a frame, seconds, one a line (relative to the pipeline file).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        timestamps: Option<PathBuf>,
        /// `timestamps` (as live) or `fast`.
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
fn default_noise() -> f32 {
    1.0
}
fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec::Synthetic {
            fps: default_fps(),
            noise: default_noise(),
        }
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
        /// Sensor noise in each bracketed exposure, a multiple of the stated sensor's (as the
        /// camera's), new every frame; 0 turns it off.
        #[serde(default = "default_noise")]
        noise: f32,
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
    /// A video file of the probe, any that ffmpeg reads: 8-bit frames, read through the probe
    /// calibration's radiometry (its response curve, where it has one).
    Video {
        /// The file (relative to the pipeline file).
        path: PathBuf,
        /// `timestamps` (the file's own times, as live) or `fast`.
        #[serde(default)]
        pace: Pace,
        /// Start over at the end.
        #[serde(default, rename = "loop")]
        looped: bool,
        /// Exposure times, seconds, that the frames cycle through: each complete bracket is
        /// merged into one HDR frame through the probe calibration's `[response]` (paper §2.1).
        /// Empty (the default): every frame on its own.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        exposures: Vec<f64>,
    },
    /// An image sequence of the probe: PNG and JPEG frames as 8-bit, EXR frames as linear
    /// radiance; a directory or a glob, in the natural order of the names.
    Images {
        /// The directory or glob (relative to the pipeline file).
        path: PathBuf,
        /// Frames per second, when there is no `timestamps` file.
        #[serde(default = "default_probe_fps")]
        fps: f64,
        /// A sidecar of one time a frame, seconds, one a line (relative to the pipeline file).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        timestamps: Option<PathBuf>,
        /// `timestamps` (as live) or `fast`.
        #[serde(default)]
        pace: Pace,
        /// Start over at the end.
        #[serde(default, rename = "loop")]
        looped: bool,
        /// Exposure times, seconds, that the frames cycle through: each complete bracket is
        /// merged into one HDR frame through the probe calibration's `[response]` (paper §2.1).
        /// Empty (the default): every frame on its own.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        exposures: Vec<f64>,
    },
    /// A V4L2 fisheye camera (cargo feature `v4l`) at a fixed exposure, or cycling a bracket.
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
        /// A bracket of manual exposures, seconds, cycled frame by frame and merged into one HDR
        /// frame per bracket through the probe calibration's `[response]` (paper §2.1). Not with
        /// `exposure_100us`.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        exposures: Vec<f64>,
        /// Frames dropped after each change of exposure while the sensor settles.
        #[serde(default = "default_settle_frames")]
        settle_frames: u32,
    },
}

fn default_settle_frames() -> u32 {
    2
}

fn default_probe_fps() -> f64 {
    10.0
}

impl Default for ProbeSpec {
    fn default() -> Self {
        ProbeSpec::Synthetic {
            fps: default_probe_fps(),
            noise: default_noise(),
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
    /// A video file, encoded by an `ffmpeg` subprocess (its container from the extension; the
    /// exit status is checked when the run ends).
    Video {
        /// The file (relative to the current directory).
        path: PathBuf,
        /// The frame rate written into the file.
        #[serde(default = "default_fps")]
        fps: f64,
        /// `playable` (H.264 4:2:0 at CRF 18, the default) or `lossless` (RGB at QP 0).
        #[serde(default)]
        quality: crate::io::VideoQuality,
    },
}

/// `[run] camera_gain`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraGainMode {
    /// The camera holds its exposure and white balance.
    #[default]
    Fixed,
    /// Track the camera's gain from the unshadowed scene.
    Track,
}

/// Where the light comes from (`[run] light`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum LightSpec {
    /// The light probe (`[run] probe`), sampled on the dome. The default.
    #[default]
    Probe,
    /// Solved from the shadows of the scene's real occluders in the camera frames themselves
    /// ([`crate::inverse`]): no probe. `light = { kind = "shadows", max-pixels = 3000 }`.
    Shadows {
        /// Pixels solved from.
        #[serde(default = "default_shadow_pixels", rename = "max-pixels")]
        max_pixels: usize,
        /// Regularization strength (absent: chosen by GCV on the first whole frame).
        #[serde(default)]
        lambda: Option<f64>,
        /// The shadow surface's albedo per pixel, an EXR of the camera's size that `relight albedo`
        /// fits from a clip (paper §3.2, a textured floor), relative to the pipeline file. Absent:
        /// the scene model's albedo.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        albedo: Option<std::path::PathBuf>,
    },
}

fn default_shadow_pixels() -> usize {
    crate::inverse::ShadowSettings::default().max_pixels
}

impl LightSpec {
    /// The solver settings of `Shadows`.
    pub fn shadow_settings(&self) -> Option<crate::inverse::ShadowSettings> {
        match *self {
            LightSpec::Probe => None,
            LightSpec::Shadows {
                max_pixels, lambda, ..
            } => Some(crate::inverse::ShadowSettings {
                max_pixels,
                lambda,
                ..Default::default()
            }),
        }
    }

    /// The albedo map of `Shadows`, as written in the file (relative to it).
    pub fn albedo_map(&self) -> Option<&std::path::Path> {
        match self {
            LightSpec::Shadows {
                albedo: Some(f), ..
            } => Some(f),
            _ => None,
        }
    }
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
    /// Probe source (unused with `light = { kind = "shadows" }`).
    #[serde(default)]
    pub probe: ProbeSpec,
    /// Where the light comes from: the probe (default) or the camera frames' shadows.
    #[serde(default, skip_serializing_if = "is_probe")]
    pub light: LightSpec,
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
    /// Fill the cells pruning drops at their mean radiance through one precomputed frame
    /// ([`crate::blend::ambient`]) instead of leaving them out: about the accuracy of every cell for
    /// the cost of the kept ones (`relight bench trade`'s `ambient` rows). Flat bundles only.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ambient_fill: bool,
    /// Temporal reuse ([`crate::blend::temporal`]): each lighting update blends only the cells whose
    /// weight changed since the last one, onto the previous blend, leaving stale the smallest changes
    /// within `max-error` of the light (added to the declared error), with a full blend every
    /// `refresh-every` updates; `temporal = { max-error = 0.005, refresh-every = 256 }`. Off when
    /// absent; not with `ambient_fill`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temporal: Option<crate::blend::temporal::TemporalSettings>,
    /// The sun and lamps as sources of their own ([`crate::sun`]): found in each probe frame,
    /// taken out of the dome, their disks traced (again when one moves by `retrace-deg`) by a
    /// background stage; `sun = { retrace-deg = 0.1, side = 16, max-sources = 8 }`, `sun = {}`
    /// for the defaults. Off when absent; with the probe's light, on the CPU or the GPU backend
    /// (whose blend adds the disks' light), not with `ambient_fill` or `temporal`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sun: Option<crate::sun::SunSettings>,
    /// Where the blend and the composite run: `"cpu"` (default), `"gpu"` (a GPU adapter, a CPU one
    /// such as lavapipe when there is no other) or `"auto"` (a hardware GPU if there is one, else
    /// the CPU); `relight run --backend` overrides it. The GPU does not combine with
    /// `ambient_fill` or `temporal`.
    #[serde(default, skip_serializing_if = "is_cpu")]
    pub backend: crate::gpu::Backend,
    /// Temporal filtering of each update's light ([`crate::probe::filter`]): each cell's radiance
    /// averaged over up to `window` updates since its light last changed, a change (beyond
    /// `threshold` standard deviations of the measured noise, in one cell or over the whole sky)
    /// passed at once; `light_filter = { window = 8, threshold = 4 }` by default, `window = 1`
    /// turns it off.
    #[serde(default, skip_serializing_if = "is_default_filter")]
    pub light_filter: crate::probe::filter::LightFilterSpec,
    /// `fixed` (the default: the camera holds its settings, as calibrated) or `track`: the
    /// camera's per-channel gain (auto exposure, auto white balance) is tracked from the scene
    /// the object leaves unshadowed and the object's pixels follow it
    /// ([`crate::composite::exposure`]; CPU compositor only).
    #[serde(default)]
    pub camera_gain: CameraGainMode,
    /// Frames in flight per ring.
    #[serde(default = "default_ring")]
    pub ring: usize,
    /// Seconds of the synthetic day.
    #[serde(default = "default_period")]
    pub day_period_s: f64,
    /// Keyframes the synthetic day is rendered at (the truth renderer, before the run starts;
    /// the camera and probe cross-fade between them). Each is a full frame of the truth
    /// renderer: fewer start a large camera sooner (`pipelines/demo-4k.toml` uses 4).
    #[serde(default = "default_keyframes")]
    pub day_keyframes: usize,
}

fn is_cpu(b: &crate::gpu::Backend) -> bool {
    *b == crate::gpu::Backend::Cpu
}

fn is_default_filter(f: &crate::probe::filter::LightFilterSpec) -> bool {
    *f == crate::probe::filter::LightFilterSpec::default()
}

fn is_probe(l: &LightSpec) -> bool {
    *l == LightSpec::Probe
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
fn default_keyframes() -> usize {
    DAY_KEYFRAMES
}

/// The synthetic day's keyframes by default (`[run] day_keyframes`).
pub const DAY_KEYFRAMES: usize = 16;

impl Default for RunSpec {
    fn default() -> Self {
        Self {
            policy: Policy::default(),
            camera: CameraSpec::default(),
            probe: ProbeSpec::default(),
            light: LightSpec::Probe,
            sink: SinkSpec::default(),
            probe_calib: None,
            pruning: default_pruning(),
            cut: None,
            ambient_fill: false,
            temporal: None,
            sun: None,
            light_filter: Default::default(),
            camera_gain: CameraGainMode::Fixed,
            backend: crate::gpu::Backend::Cpu,
            ring: default_ring(),
            day_period_s: default_period(),
            day_keyframes: default_keyframes(),
        }
    }
}
