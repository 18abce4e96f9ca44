//! What the stages of a run share ([`Shared`]): the flags that end it, its first error, its
//! limits and the counters its report is made of.

use super::PipelineError;
use super::update::Lighting;
use hdrhistogram::Histogram;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// When to stop, and how the report cuts the run into windows.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Wall-clock duration.
    pub duration: Option<Duration>,
    /// Camera frames.
    pub frames: Option<u64>,
    /// Length of the report's latency windows (default a minute).
    pub window: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            duration: None,
            frames: None,
            window: Duration::from_secs(60),
        }
    }
}

/// A histogram of microseconds up to an hour, 3 significant digits; allocated once.
pub(super) fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 3_600_000_000, 3)
        .unwrap_or_else(|_| Histogram::new(3).unwrap_or_else(|_| unreachable!()))
}

/// Record a duration in microseconds (clamped into the histogram's range).
pub(super) fn record(h: &mut Histogram<u64>, d: std::time::Duration) {
    let us = (d.as_micros() as u64).clamp(1, 3_600_000_000);
    let _ = h.record(us);
}

/// Runs a closure when dropped (also during a panic's unwinding).
pub(super) struct OnDrop<F: FnMut()>(pub(super) F);

impl<F: FnMut()> Drop for OnDrop<F> {
    fn drop(&mut self) {
        (self.0)();
    }
}

/// What the stages share: the flags that end a run, its first error, and the counters the report
/// is made of. Every counter is written with `Relaxed` ordering (each is read only after the
/// stages are joined); the flags with `Release` / `Acquire`.
pub(super) struct Shared {
    pub(super) live: bool,
    pub(super) limits: Limits,
    pub(super) started: Instant,
    /// Any stage sets it to end the run (an error, a limit, a panic).
    pub(super) stop: AtomicBool,
    /// The sink has ended (so the timer and the probe stop too).
    pub(super) done: AtomicBool,
    /// The live lighting stage has ended (its probe stream finished).
    pub(super) lighting_ended: AtomicBool,
    /// Set by the lighting stage when it has published its first update (live): the camera
    /// starts then, so that no frame is dropped waiting for the first light.
    pub(super) first_lighting: AtomicBool,
    /// The first error of any stage.
    pub(super) error: Mutex<Option<PipelineError>>,
    pub(super) frames_in: AtomicU64,
    pub(super) frames_out: AtomicU64,
    pub(super) cam_drops: AtomicU64,
    pub(super) probe_drops: AtomicU64,
    pub(super) sink_drops: AtomicU64,
    pub(super) updates: AtomicU64,
    pub(super) kept_sum: AtomicU64,
    /// Σ sources blended as disks of their own, over updates (`[run] sun`).
    pub(super) sun_sum: AtomicU64,
    /// Traces of the sources' frames so far (the most any update reported).
    pub(super) sun_traces: AtomicU64,
    /// Microseconds the sun stage spent tracing.
    pub(super) sun_trace_us: AtomicU64,
    /// Searches for suns in the shadows the sun stage made.
    pub(super) sun_searches: AtomicU64,
    /// Microseconds they took.
    pub(super) sun_search_us: AtomicU64,
    /// Probe pixels left out as non-finite or negative, over every update.
    pub(super) invalid_sum: AtomicU64,
    /// Frames composited before any lighting arrived (passed through as the camera saw them).
    pub(super) unlit: AtomicU64,
    /// Declared errors summed in parts per billion (a lock-free f64 sum is not needed for a mean).
    pub(super) error_sum: AtomicU64,
    /// Nanoseconds since `started` of the last camera frame, the first and the last sink write.
    pub(super) last_in: AtomicU64,
    pub(super) first_out: AtomicU64,
    pub(super) last_out: AtomicU64,
    pub(super) first_in: Mutex<Option<Instant>>,
    /// The light-from-shadows solves (written by the one stage that makes lighting updates).
    pub(super) shadows: Mutex<ShadowTally>,
}

/// Sums over the light-from-shadows solves.
pub(super) struct ShadowTally {
    pub(super) solve_us: Histogram<u64>,
    pub(super) observable: u64,
    pub(super) unobservable: u64,
    pub(super) residual_sum: f64,
    pub(super) parameters_sum: f64,
    pub(super) condition_sum: f64,
    pub(super) lambda: f64,
    /// Updates whose frame did not fit the modelled scene ([`crate::inverse::fit`]).
    pub(super) misfits: u64,
    /// Consecutive ones up to the last update, and when the first of them was (seconds into the
    /// run).
    pub(super) misfit_streak: (u64, f64),
    /// The start of the first sustained mismatch ([`SUSTAINED_MISFIT`] updates in a row), and the
    /// fit that made it sustained.
    pub(super) mismatch: Option<(f64, crate::inverse::fit::SceneFit)>,
}

/// Updates in a row that do not fit the modelled scene before the run warns (a single frame can
/// miss: a person walking through, a flash; a bumped camera misses every frame from then on).
pub const SUSTAINED_MISFIT: u64 = 10;

impl Shared {
    pub(super) fn new(live: bool, limits: Limits) -> Self {
        Self {
            live,
            limits,
            started: Instant::now(),
            stop: AtomicBool::new(false),
            done: AtomicBool::new(false),
            lighting_ended: AtomicBool::new(false),
            first_lighting: AtomicBool::new(false),
            error: Mutex::new(None),
            frames_in: AtomicU64::new(0),
            frames_out: AtomicU64::new(0),
            cam_drops: AtomicU64::new(0),
            probe_drops: AtomicU64::new(0),
            sink_drops: AtomicU64::new(0),
            updates: AtomicU64::new(0),
            kept_sum: AtomicU64::new(0),
            sun_sum: AtomicU64::new(0),
            sun_traces: AtomicU64::new(0),
            sun_trace_us: AtomicU64::new(0),
            sun_searches: AtomicU64::new(0),
            sun_search_us: AtomicU64::new(0),
            invalid_sum: AtomicU64::new(0),
            unlit: AtomicU64::new(0),
            error_sum: AtomicU64::new(0),
            last_in: AtomicU64::new(0),
            first_out: AtomicU64::new(u64::MAX),
            last_out: AtomicU64::new(0),
            first_in: Mutex::new(None),
            shadows: Mutex::new(ShadowTally {
                solve_us: histogram(),
                observable: 0,
                unobservable: 0,
                residual_sum: 0.0,
                parameters_sum: 0.0,
                condition_sum: 0.0,
                lambda: 0.0,
                misfits: 0,
                misfit_streak: (0, 0.0),
                mismatch: None,
            }),
        }
    }

    /// Record `e` (the first one wins) and stop the run.
    pub(super) fn fail(&self, e: PipelineError) {
        if let Ok(mut slot) = self.error.lock() {
            slot.get_or_insert(e);
        }
        self.stop.store(true, Ordering::Release);
    }

    pub(super) fn stopped(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    pub(super) fn finished(&self) -> bool {
        self.done.load(Ordering::Acquire)
    }

    /// A guard that stops the whole run if its stage unwinds, so no other stage waits for it; the
    /// panic itself becomes the run's error when the stage is joined.
    pub(super) fn stop_on_panic(&self) -> OnDrop<impl FnMut() + '_> {
        OnDrop(|| {
            if std::thread::panicking() {
                self.stop.store(true, Ordering::Release);
                self.done.store(true, Ordering::Release);
            }
        })
    }

    /// Count one lighting update.
    pub(super) fn count_update(&self, l: &Lighting) {
        let ppb = (l.estimated_error.clamp(0.0, 1e3) * 1e9) as u64;
        self.updates.fetch_add(1, Ordering::Relaxed);
        self.kept_sum.fetch_add(l.kept as u64, Ordering::Relaxed);
        self.sun_sum.fetch_add(l.suns as u64, Ordering::Relaxed);
        self.sun_traces.fetch_max(l.sun_traces, Ordering::Relaxed);
        self.invalid_sum
            .fetch_add(l.invalid_pixels, Ordering::Relaxed);
        self.error_sum.fetch_add(ppb, Ordering::Relaxed);
        if let (Some(e), Ok(mut t)) = (&l.shadow, self.shadows.lock()) {
            record(
                &mut t.solve_us,
                Duration::from_secs_f64(e.solve_ms.max(0.0) * 1e-3),
            );
            if e.observable {
                t.observable += 1;
                t.residual_sum += e.residual;
                t.parameters_sum += e.effective_parameters;
                t.condition_sum += e.condition;
            } else {
                t.unobservable += 1;
            }
            t.lambda = e.lambda;
            if let Some(fit) = &l.fit {
                count_fit(&mut t, fit, l.probe_timestamp_ns as f64 * 1e-9);
            }
        }
    }
}

/// Track whether the frames fit the modelled scene (`at`: the solved frame's stream time, seconds:
/// a replay's recorded time, a live source's time since its start); warn once when they stop
/// doing so for [`SUSTAINED_MISFIT`] updates in a row.
fn count_fit(t: &mut ShadowTally, fit: &crate::inverse::fit::SceneFit, at: f64) {
    if fit.fits() {
        t.misfit_streak = (0, 0.0);
        return;
    }
    t.misfits += 1;
    if t.misfit_streak.0 == 0 {
        t.misfit_streak.1 = at;
    }
    t.misfit_streak.0 += 1;
    if t.misfit_streak.0 == SUSTAINED_MISFIT && t.mismatch.is_none() {
        tracing::warn!(
            "the camera frames have not fit the modelled scene since {:.2} s (stream time): {}",
            t.misfit_streak.1,
            fit.explain()
        );
        t.mismatch = Some((t.misfit_streak.1, fit.clone()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inverse::ShadowEstimate;
    use crate::inverse::fit::SceneFit;

    fn update(broad: f64, at_ms: u64) -> Lighting {
        Lighting {
            probe_timestamp_ns: at_ms * 1_000_000,
            shadow: Some(ShadowEstimate {
                radiance: Vec::new(),
                extra_radiance: Vec::new(),
                suns: Vec::new(),
                sun_evaluations: 0,
                observable: true,
                lambda: 1e-3,
                effective_parameters: 10.0,
                condition: 1e3,
                residual: 0.02,
                pixels: 3000,
                usable: [3000; 3],
                solves: 1,
                converged: true,
                solve_ms: 1.0,
            }),
            fit: Some(SceneFit {
                residual: 0.02,
                broad,
                local: 0.0,
                misfit_pixels: Vec::new(),
                pixels: 3000,
            }),
            ..Default::default()
        }
    }

    /// A mismatch is sustained after `SUSTAINED_MISFIT` updates in a row, and dated from the first
    /// of them; fewer in a row (a passer-by) are counted but not warned about.
    #[test]
    fn a_sustained_mismatch_is_reported_from_its_start() {
        let sh = Shared::new(true, Limits::default());
        let mut ms = 0;
        let mut next = |broad: f64| {
            ms += 100;
            sh.count_update(&update(broad, ms));
        };
        for _ in 0..3 {
            next(0.0);
        }
        for _ in 0..SUSTAINED_MISFIT - 1 {
            next(0.9);
        }
        next(0.0);
        assert!(
            sh.shadows.lock().unwrap().mismatch.is_none(),
            "9 in a row are not sustained"
        );
        // The streak that is: from the update at 1.4 s on.
        for _ in 0..SUSTAINED_MISFIT + 5 {
            next(0.9);
        }
        let t = sh.shadows.lock().unwrap();
        let (since, fit) = t.mismatch.clone().expect("sustained");
        assert!((since - 1.4).abs() < 1e-9, "dated {since} s");
        assert!(!fit.fits());
        assert_eq!(t.misfits, 2 * SUSTAINED_MISFIT - 1 + 5);
    }
}
