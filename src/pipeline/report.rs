//! What a run measured: rates, drops per stage, latency and lighting age.

use super::shared::Shared;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Percentiles of a latency, milliseconds.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// From a histogram of microseconds.
    pub fn of(h: &Histogram<u64>) -> Self {
        let ms = |v: u64| v as f64 / 1e3;
        if h.is_empty() {
            return Self {
                p50: 0.0,
                p99: 0.0,
                max: 0.0,
            };
        }
        Self {
            p50: ms(h.value_at_quantile(0.5)),
            p99: ms(h.value_at_quantile(0.99)),
            max: ms(h.max()),
        }
    }
}

/// Frames dropped, per stage.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Dropped {
    /// Camera frames the source could not hand on (no free buffer, ring full).
    pub camera_source: u64,
    /// Camera frames the compositor skipped to catch up with the newest.
    pub compositor: u64,
    /// Probe frames the source could not hand on.
    pub probe_source: u64,
    /// Probe frames the lighting stage skipped for a newer one.
    pub lighting: u64,
    /// Composited frames the sink could not take in time.
    pub sink: u64,
}

/// The report of `relight run`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunReport {
    /// What went wrong without stopping the run, one sentence each: a recording that ends in a
    /// partial record, frames that went out unlit (no lighting received), stale lighting, bad frames
    /// a source skipped, non-finite or negative probe pixels replaced. Empty when all was well.
    pub warnings: Vec<String>,
    /// `live` or `lossless`.
    pub policy: String,
    /// What the camera frames came from (a file and its stream, a device, the synthetic day).
    pub camera_source: String,
    /// The camera's gain against the probe's light: tracked (`[run] camera_gain = "track"`) or
    /// measured (the probe's light on the CPU); none with the light from shadows or on the GPU.
    pub camera_gain: Option<CameraGain>,
    /// What the probe frames came from.
    pub probe_source: String,
    /// Where the blend and the composite ran: `cpu`, or `gpu: ` and the adapter's name, type,
    /// backend and driver.
    pub backend: String,
    /// Seconds from the first camera frame to the last output.
    pub seconds: f64,
    /// Camera frames delivered by the source.
    pub frames_in: u64,
    /// Frames written by the sink.
    pub frames_out: u64,
    /// Camera frame rate: `(frames_in − 1)` over the time from the first frame to the last.
    pub fps_in: f64,
    /// Output frame rate, likewise between the first and the last frame written.
    pub fps_out: f64,
    /// Probe frames turned into lighting.
    pub lighting_updates: u64,
    /// Drops per stage.
    pub dropped: Dropped,
    /// Capture → written, milliseconds.
    pub latency_ms: Percentiles,
    /// Age of the lighting used at composite time (its probe capture → composite), milliseconds.
    pub lighting_age_ms: Percentiles,
    /// Lighting update (sample + prune + blend), milliseconds.
    pub lighting_ms: Percentiles,
    /// Composite, milliseconds.
    pub composite_ms: Percentiles,
    /// Mean sources blended per lighting update (cells kept by pruning, frames of a cut).
    pub kept_mean: f64,
    /// Mean sources blended as disks of their own per update (`[run] sun`; 0 without).
    #[serde(default)]
    pub sun_sources_mean: f64,
    /// Times the sources' frames were traced (`[run] sun`).
    #[serde(default)]
    pub sun_traces: u64,
    /// Seconds the background sun stage spent tracing them (live runs).
    #[serde(default)]
    pub sun_trace_seconds: f64,
    /// Searches for suns in the shadows the background sun stage made (live runs of the light
    /// from shadows with `[run] sun`), and the seconds they took.
    #[serde(default)]
    pub sun_searches: u64,
    /// Seconds of those searches.
    #[serde(default)]
    pub sun_search_seconds: f64,
    /// Mean error bound the light model declared per update (relative L1 of the blend).
    pub estimated_error_mean: f64,
    /// Memory over the run (Linux; absent elsewhere).
    pub memory: Option<Memory>,
    /// The light-from-shadows solves (none with a probe).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shadows: Option<ShadowStats>,
    /// The run cut into windows of [`super::Limits::window`] (a minute by default): the p99
    /// latency of each, to see whether latency drifts over a long run.
    pub windows: Vec<Window>,
    /// The composites' flicker ([`super::flicker`]): the relative temporal standard deviation of
    /// the mean over the shadowed and over the object pixels, after the first 30 frames
    /// (meaningful under a static sky; under a moving one it holds the sky's change).
    pub flicker: Option<super::flicker::Flicker>,
}

/// The camera's gain against the light, read from the unshadowed scene
/// ([`crate::composite::exposure`]): tracked and applied (`[run] camera_gain = "track"`), or only
/// measured (the probe's light on the CPU path), the check that the camera still holds its
/// radiometric calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraGain {
    /// Whether it scaled the object's pixels (`track`) or was only measured.
    pub tracked: bool,
    /// Whether it held the calibration: never further than
    /// [`crate::composite::exposure::GAIN_DRIFT`] from 1 for
    /// [`crate::composite::exposure::SUSTAINED_DRIFT`] frames in a row.
    pub holds_calibration: bool,
    /// The most frames in a row it was further than that.
    pub longest_drift: u64,
    /// The frame (counting the estimates from 0) where the first sustained drift began.
    pub drift_since_frame: Option<u64>,
    /// The last estimate, per channel (1: the camera as calibrated).
    pub last: [f32; 3],
    /// The smallest estimate per channel over the run.
    pub min: [f32; 3],
    /// The largest.
    pub max: [f32; 3],
    /// Frames it was estimated on.
    pub estimates: u64,
}

/// What the light-from-shadows solver did over a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShadowStats {
    /// Frames solved.
    pub solves: u64,
    /// Of which unobservable (the last good light kept).
    pub unobservable: u64,
    /// Median solve time, ms.
    pub solve_ms_p50: f64,
    /// 99th percentile solve time, ms.
    pub solve_ms_p99: f64,
    /// Mean relative residual of the observable solves.
    pub residual_mean: f64,
    /// Mean effective number of parameters (conditioning) of the observable solves.
    pub effective_parameters_mean: f64,
    /// Mean condition number of the observable solves' regularized systems.
    pub condition_mean: f64,
    /// The regularization strength of the last solve.
    pub lambda: f64,
    /// Solves whose camera frame did not fit the modelled scene ([`crate::inverse::fit`]).
    pub misfit_solves: u64,
    /// The stream time (seconds: a replay's recorded time, a live source's since its start) of the
    /// frame where the first sustained mismatch began (10 updates in a row that did not fit), if
    /// there was one.
    pub mismatch_since_s: Option<f64>,
}

/// Resident memory over a run, KiB (`VmRSS` of `/proc/self/status`).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Memory {
    /// After start-up: sampled [`STARTUP`] after the first frame was written (rings, pools and
    /// histograms are allocated by then).
    pub rss_start_kib: u64,
    /// At the end of the run, before the stages' buffers are freed.
    pub rss_end_kib: u64,
    /// The largest sample (one a second).
    pub rss_max_kib: u64,
}

/// Time after the first written frame at which the start-up RSS is taken.
pub const STARTUP: std::time::Duration = std::time::Duration::from_secs(2);

/// One window of a run.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Window {
    /// Seconds from the run's start to the window's end.
    pub end_s: f64,
    /// Frames written in the window.
    pub frames: u64,
    /// Their p99 latency (capture → written), milliseconds.
    pub latency_p99_ms: f64,
}

/// This process's resident set size, KiB, where the OS says (Linux `/proc/self/status`).
pub fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Live lighting older than this at a composite (p99), or than three mean update intervals if
/// that is longer, is reported as stale: at a 10 Hz probe a healthy age is ≈ 100–200 ms, so a
/// second means the lighting stage or the probe fell behind.
const STALE_LIGHTING: Duration = Duration::from_secs(1);

/// The histograms a run's report is made of.
pub(super) struct Histograms {
    pub(super) latency: Histogram<u64>,
    pub(super) age: Histogram<u64>,
    pub(super) lighting: Histogram<u64>,
    pub(super) composite: Histogram<u64>,
}

/// The report of a run that ended without an error, and its warnings.
#[allow(clippy::too_many_arguments)]
pub(super) fn summarize(
    sh: &Shared,
    mut warnings: Vec<String>,
    hist: Histograms,
    probe_dropped: u64,
    compositor_dropped: u64,
    memory: Option<Memory>,
    windows: Vec<Window>,
) -> RunReport {
    let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let t_first = sh
        .first_in
        .lock()
        .ok()
        .and_then(|t| *t)
        .unwrap_or(sh.started);
    let seconds = t_first.elapsed().as_secs_f64().max(1e-9);
    // Rates over the frames' own span: (n − 1) intervals between the first and the last.
    let rate = |n: u64, first_ns: u64, last_ns: u64| {
        if n < 2 || last_ns <= first_ns {
            0.0
        } else {
            (n - 1) as f64 / ((last_ns - first_ns) as f64 * 1e-9)
        }
    };
    let first_in_ns = t_first.duration_since(sh.started).as_nanos() as u64;
    let (fin, fout, upd) = (load(&sh.frames_in), load(&sh.frames_out), load(&sh.updates));
    let n_unlit = load(&sh.unlit);
    if n_unlit > 0 {
        warnings.push(format!(
            "no lighting received for {n_unlit} of {fout} frames: they went out as the camera saw them \
             (the probe delivered {upd} usable frames)"
        ));
    }
    let invalid = load(&sh.invalid_sum);
    if invalid > 0 {
        warnings.push(format!(
            "{invalid} probe pixels over {upd} lighting updates were non-finite or negative: left \
             out of their cells' means (cells with none left took their neighbours' light)"
        ));
    }
    if let Some((since, fit)) = sh.shadows.lock().ok().and_then(|t| t.mismatch.clone()) {
        warnings.push(format!(
            "the camera frames did not fit the modelled scene from {since:.2} s (stream time) on \
             ({} updates in a row or more): {}",
            super::shared::SUSTAINED_MISFIT,
            fit.explain()
        ));
    }
    let age_p = Percentiles::of(&hist.age);
    // A slow probe is not stale lighting: the bound is a second or three update intervals.
    let stale_ms = (STALE_LIGHTING.as_secs_f64() * 1e3).max(3e3 * seconds / upd.max(1) as f64);
    if sh.live && upd > 0 && age_p.p99 > stale_ms {
        warnings.push(format!(
            "stale lighting: p99 age {:.0} ms at a composite, more than {stale_ms:.0} ms (a second or \
             three lighting intervals: the probe or the lighting stage fell behind)",
            age_p.p99
        ));
    }
    for w in &warnings {
        tracing::warn!("{w}");
    }
    RunReport {
        warnings,
        policy: if sh.live { "live" } else { "lossless" }.into(),
        camera_source: String::new(),
        camera_gain: None,
        probe_source: String::new(),
        backend: "cpu".into(),
        seconds,
        frames_in: fin,
        frames_out: fout,
        fps_in: rate(fin, first_in_ns, load(&sh.last_in)),
        fps_out: rate(fout, load(&sh.first_out), load(&sh.last_out)),
        lighting_updates: upd,
        dropped: Dropped {
            camera_source: load(&sh.cam_drops),
            compositor: compositor_dropped,
            probe_source: load(&sh.probe_drops),
            lighting: probe_dropped,
            sink: load(&sh.sink_drops),
        },
        latency_ms: Percentiles::of(&hist.latency),
        lighting_age_ms: age_p,
        lighting_ms: Percentiles::of(&hist.lighting),
        composite_ms: Percentiles::of(&hist.composite),
        kept_mean: load(&sh.kept_sum) as f64 / upd.max(1) as f64,
        sun_sources_mean: load(&sh.sun_sum) as f64 / upd.max(1) as f64,
        sun_traces: load(&sh.sun_traces),
        sun_trace_seconds: load(&sh.sun_trace_us) as f64 * 1e-6,
        sun_searches: load(&sh.sun_searches),
        sun_search_seconds: load(&sh.sun_search_us) as f64 * 1e-6,
        estimated_error_mean: load(&sh.error_sum) as f64 * 1e-9 / upd.max(1) as f64,
        memory,
        windows,
        flicker: None,
        shadows: sh.shadows.lock().ok().and_then(|t| {
            let n = t.observable + t.unobservable;
            (n > 0).then(|| {
                let p = Percentiles::of(&t.solve_us);
                ShadowStats {
                    solves: n,
                    unobservable: t.unobservable,
                    solve_ms_p50: p.p50,
                    solve_ms_p99: p.p99,
                    residual_mean: t.residual_sum / t.observable.max(1) as f64,
                    effective_parameters_mean: t.parameters_sum / t.observable.max(1) as f64,
                    condition_mean: t.condition_sum / t.observable.max(1) as f64,
                    lambda: t.lambda,
                    misfit_solves: t.misfits,
                    mismatch_since_s: t.mismatch.as_ref().map(|m| m.0),
                }
            })
        }),
    }
}
