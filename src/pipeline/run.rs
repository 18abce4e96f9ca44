//! The stages on their threads, and the policies that connect them.
//!
//! ```text
//! camera source ──ring──▶ compositor ──ring──▶ sink
//! probe source ──ring──▶ lighting (sample, prune, blend) ──latest-value slot──▶ compositor
//! ```
//!
//! *Live*: the compositor takes the newest camera frame (older ones are dropped and counted) and the
//! newest published lighting, never waiting for a blend; a source with no free buffer reads into its
//! private spare and drops that frame. Latency stays bounded whatever a stage costs.
//! *Lossless*: every frame in order; sources wait for free buffers; the compositor applies each probe
//! frame whose timestamp is not after the camera frame's (and the first probe frame in any case, so
//! the first camera frames are lit), itself, in stream order — so two runs give identical output.

use super::link::{IDLE, link};
use super::report::{
    Dropped, Memory, Percentiles, RunReport, STARTUP, Window, histogram, record, rss_kib,
};
use super::{PipelineError, Policy};
use crate::blend::{BlendSums, ambient::AmbientFill, tiled::blend_into};
use crate::bundle::Bundle;
use crate::composite::Compositor;
use crate::light::{CutBudget, choose};
use crate::probe::ProbeSampler;
use crate::prune::Pruning;
use crate::stream::{CameraSource, ProbeSource, Sink};
use crate::stream::{ProbeImage, VideoFrame};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// How long the compositor waits for the first lighting before it composites unlit (pass-through)
/// frames; a probe stream that ends without a frame ends the wait at once.
const FIRST_LIGHTING_TIMEOUT: Duration = Duration::from_secs(30);

/// Live lighting older than this at a composite (p99), or than three mean update intervals if
/// that is longer, is reported as stale: at a 10 Hz probe a healthy age is ≈ 100–200 ms, so a
/// second means the lighting stage or the probe fell behind.
const STALE_LIGHTING: Duration = Duration::from_secs(1);

/// The text of a panic's payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

/// Runs a closure when dropped (also during a panic's unwinding).
struct OnDrop<F: FnMut()>(F);

impl<F: FnMut()> Drop for OnDrop<F> {
    fn drop(&mut self) {
        (self.0)();
    }
}

/// The lighting the compositor uses: blended sums and where they came from.
#[derive(Debug, Clone, Default)]
pub struct Lighting {
    /// The blend.
    pub sums: BlendSums,
    /// When its probe frame was captured (none before the first update).
    pub probe_captured: Option<Instant>,
    /// Its probe frame's stream timestamp.
    pub probe_timestamp_ns: u64,
    /// Cells kept.
    pub kept: usize,
    /// The error bound the light model declared (pruning's dropped energy fraction, the cut's
    /// estimate).
    pub estimated_error: f64,
    /// Probe pixels of this update left out as non-finite or negative.
    pub invalid_pixels: u64,
}

/// What the per-frame math needs.
pub struct Method<'a> {
    /// The baked frames.
    pub bundle: &'a Bundle,
    /// The probe's pixel → cell table.
    pub sampler: &'a ProbeSampler,
    /// Per-source energy, for pruning and the cut.
    pub energy: &'a [f64],
    /// Per fine cell of a nested bundle, for the cut ([`crate::cut::fine_variation`]); empty for a
    /// flat bundle.
    pub variation: &'a [f64],
    /// The pruning rule of a flat bundle.
    pub pruning: Pruning,
    /// The cut's budget for a nested bundle (see [`crate::light`]).
    pub cut: CutBudget,
    /// Ambient fill of the cells pruning drops (`[run] ambient_fill`; flat bundles only).
    pub fill: Option<&'a AmbientFill>,
}

impl Method<'_> {
    fn update(&self, probe: &ProbeImage, into: &mut Lighting) -> Result<(), PipelineError> {
        let w = self.sampler.sample(&probe.view())?;
        let c = choose(
            self.bundle,
            self.energy,
            self.variation,
            self.pruning,
            self.cut,
            &w.radiance,
        );
        match self.fill.filter(|_| self.bundle.nested().is_none()) {
            Some(fill) => {
                let (_, mean) = fill.blend(
                    self.bundle,
                    &c.weights,
                    self.energy,
                    &c.report.kept,
                    &mut into.sums,
                );
                into.kept = c.report.kept.len() + 1;
                into.estimated_error =
                    AmbientFill::bound(&c.weights, self.energy, &c.report.kept, mean);
            }
            None => {
                blend_into(self.bundle, &c.weights, &c.report.kept, &mut into.sums);
                into.kept = c.report.kept.len();
                into.estimated_error = c.report.dropped_energy_fraction;
            }
        }
        into.probe_captured = Some(probe.captured);
        into.probe_timestamp_ns = probe.timestamp_ns;
        into.invalid_pixels = w.invalid_pixels;
        Ok(())
    }
}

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

/// Run the stages until a source ends or a limit is reached.
///
/// # Errors
/// The first error of any stage (a source, the probe sampler, the compositor, the sink).
pub fn run(
    method: &Method<'_>,
    mut camera: Box<dyn CameraSource>,
    mut probe: Box<dyn ProbeSource>,
    mut sink: Box<dyn Sink>,
    policy: Policy,
    limits: Limits,
    ring: usize,
) -> Result<RunReport, PipelineError> {
    let live = policy == Policy::Live;
    let (w, h) = camera.size();
    let (pw, ph) = probe.size();
    let (mut cam_tx, mut cam_rx) = link(ring, 3, || VideoFrame::new(w, h));
    let (mut probe_tx, probe_rx) = link(ring, 3, || ProbeImage::new(pw, ph));
    let (mut out_tx, mut out_rx) = link(ring, 3, || VideoFrame::new(w, h));
    let (mut light_in, mut light_out) =
        triple_buffer::TripleBuffer::new(&Lighting::default()).split();
    let stop = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    let error: Mutex<Option<PipelineError>> = Mutex::new(None);
    let fail = |e: PipelineError| {
        if let Ok(mut slot) = error.lock() {
            slot.get_or_insert(e);
        }
        stop.store(true, Ordering::Release);
    };
    let (frames_in, frames_out, cam_drops, probe_drops, sink_drops, updates) = (
        AtomicU64::new(0),
        AtomicU64::new(0),
        AtomicU64::new(0),
        AtomicU64::new(0),
        AtomicU64::new(0),
        AtomicU64::new(0),
    );
    let kept_sum = AtomicU64::new(0);
    // Probe pixels left out as non-finite or negative, over every update.
    let invalid_sum = AtomicU64::new(0);
    // Frames composited before any lighting arrived (passed through as the camera saw them).
    let unlit = AtomicU64::new(0);
    // Set when the live lighting stage has ended (its probe stream finished).
    let lighting_ended = AtomicBool::new(false);
    // Declared errors summed in parts per billion (a lock-free f64 sum is not needed for a mean).
    let error_sum = AtomicU64::new(0);
    let ppb = |e: f64| (e.clamp(0.0, 1e3) * 1e9) as u64;
    // Nanoseconds since `started` of the first and last camera frame and sink write (for rates).
    let (last_in, first_out, last_out) = (
        AtomicU64::new(0),
        AtomicU64::new(u64::MAX),
        AtomicU64::new(0),
    );
    let first_in: Mutex<Option<Instant>> = Mutex::new(None);
    let started = Instant::now();
    let mut probe_rx = Some(probe_rx);
    let lighting_rx = if live { probe_rx.take() } else { None };
    let compositor_rx = probe_rx.take();

    // Stops the whole run when a stage unwinds, so no other stage waits for it; the panic itself
    // becomes the run's error at the join below.
    let stop_on_panic = || {
        OnDrop(|| {
            if std::thread::panicking() {
                stop.store(true, Ordering::Release);
                done.store(true, Ordering::Release);
            }
        })
    };
    let (latency, age, lighting_ms, composite_ms, probe_dropped, memory, windows) =
        std::thread::scope(|s| {
            // Camera source.
            let camera_thread = s.spawn(|| {
                let _span = tracing::info_span!("camera_source").entered();
                let _stop = stop_on_panic();
                let _closer = cam_tx.closer();
                let mut spare = cam_tx.take();
                while !stop.load(Ordering::Acquire) {
                    if limits
                        .frames
                        .is_some_and(|n| frames_in.load(Ordering::Relaxed) >= n)
                    {
                        break;
                    }
                    let (mut f, private) = match cam_tx.take() {
                        Some(f) => (f, false),
                        None if live => match spare.take() {
                            Some(f) => (f, true),
                            None => break,
                        },
                        None => {
                            std::thread::sleep(IDLE);
                            continue;
                        }
                    };
                    match camera.next(&mut f) {
                        Ok(true) => {}
                        Ok(false) => break,
                        Err(e) => {
                            fail(e.into());
                            break;
                        }
                    }
                    last_in.store(
                        f.captured.duration_since(started).as_nanos() as u64,
                        Ordering::Relaxed,
                    );
                    if frames_in.fetch_add(1, Ordering::Relaxed) == 0 {
                        if let Ok(mut t) = first_in.lock() {
                            *t = Some(f.captured);
                        }
                    }
                    if private {
                        cam_drops.fetch_add(1, Ordering::Relaxed);
                        spare = Some(f);
                        continue;
                    }
                    if let Err(back) =
                        cam_tx.send_or_wait(f, !live, || stop.load(Ordering::Acquire))
                    {
                        if live {
                            cam_drops.fetch_add(1, Ordering::Relaxed);
                            spare = spare.or(Some(back));
                        }
                    }
                }
                cam_tx.close();
            });

            // Probe source.
            let probe_thread = s.spawn(|| {
                let _span = tracing::info_span!("probe_source").entered();
                let _stop = stop_on_panic();
                let _closer = probe_tx.closer();
                while !stop.load(Ordering::Acquire) && !done.load(Ordering::Acquire) {
                    let Some(mut p) = probe_tx.take() else {
                        std::thread::sleep(IDLE);
                        continue;
                    };
                    match probe.next(&mut p) {
                        Ok(true) => {}
                        Ok(false) => break,
                        Err(e) => {
                            fail(e.into());
                            break;
                        }
                    }
                    let give_up = || stop.load(Ordering::Acquire) || done.load(Ordering::Acquire);
                    if probe_tx.send_or_wait(p, !live, give_up).is_err() && live {
                        probe_drops.fetch_add(1, Ordering::Relaxed);
                    }
                }
                probe_tx.close();
            });

            // Lighting (live only): newest probe frame → newest blend.
            let light_in = &mut light_in;
            let (fail, updates, kept_sum, error_sum, done, lighting_ended, invalid_sum) = (
                &fail,
                &updates,
                &kept_sum,
                &error_sum,
                &done,
                &lighting_ended,
                &invalid_sum,
            );
            let lighting = s.spawn(move || {
                let _span = tracing::info_span!("lighting").entered();
                let _stop = stop_on_panic();
                let mut hist = histogram();
                let Some(mut probe_rx) = lighting_rx else {
                    return (hist, 0);
                };
                loop {
                    match probe_rx.recv_newest() {
                        Some(p) => {
                            let t0 = Instant::now();
                            if let Err(e) = method.update(&p, light_in.input_buffer_mut()) {
                                fail(e);
                                break;
                            }
                            let l = light_in.input_buffer_mut();
                            kept_sum.fetch_add(l.kept as u64, Ordering::Relaxed);
                            invalid_sum.fetch_add(l.invalid_pixels, Ordering::Relaxed);
                            error_sum.fetch_add(ppb(l.estimated_error), Ordering::Relaxed);
                            light_in.publish();
                            updates.fetch_add(1, Ordering::Relaxed);
                            record(&mut hist, t0.elapsed());
                            probe_rx.recycle(p);
                        }
                        None if probe_rx.finished() || done.load(Ordering::Acquire) => break,
                        None => std::thread::sleep(IDLE),
                    }
                }
                lighting_ended.store(true, Ordering::Release);
                (hist, probe_rx.dropped())
            });

            // Compositor.
            let compositor = s.spawn(|| {
                let _span = tracing::info_span!("compositor").entered();
                let _stop = stop_on_panic();
                let _closer = out_tx.closer();
                let (mut age_h, mut comp_h, mut light_h) = (histogram(), histogram(), histogram());
                let mut probe_rx = compositor_rx;
                let compositor = Compositor::default();
                let mut own = Lighting::default();
                let mut pending: Option<ProbeImage> = None;
                let mut spare_out: Option<VideoFrame> = None;
                if live {
                    let t0 = Instant::now();
                    while !light_out.updated() {
                        if stop.load(Ordering::Acquire)
                            || t0.elapsed() > FIRST_LIGHTING_TIMEOUT
                            || lighting_ended.load(Ordering::Acquire)
                        {
                            break;
                        }
                        std::thread::sleep(IDLE);
                    }
                }
                loop {
                    let frame = if live {
                        cam_rx.recv_newest()
                    } else {
                        cam_rx.recv()
                    };
                    let Some(frame) = frame else {
                        if cam_rx.finished() {
                            break;
                        }
                        std::thread::sleep(IDLE);
                        continue;
                    };
                    if !live {
                        // Apply every probe frame up to this camera frame's time, in order.
                        while let Some(probe_rx) = probe_rx.as_mut() {
                            if pending.is_none() {
                                pending = probe_rx.recv();
                                if pending.is_none() {
                                    if probe_rx.finished() || stop.load(Ordering::Acquire) {
                                        break;
                                    }
                                    std::thread::sleep(IDLE);
                                    continue;
                                }
                            }
                            match pending.take() {
                                Some(p)
                                    if p.timestamp_ns <= frame.timestamp_ns
                                        || own.probe_captured.is_none() =>
                                {
                                    let t0 = Instant::now();
                                    if let Err(e) = method.update(&p, &mut own) {
                                        fail(e);
                                    }
                                    updates.fetch_add(1, Ordering::Relaxed);
                                    kept_sum.fetch_add(own.kept as u64, Ordering::Relaxed);
                                    invalid_sum.fetch_add(own.invalid_pixels, Ordering::Relaxed);
                                    error_sum
                                        .fetch_add(ppb(own.estimated_error), Ordering::Relaxed);
                                    record(&mut light_h, t0.elapsed());
                                    probe_rx.recycle(p);
                                }
                                other => {
                                    pending = other;
                                    break;
                                }
                            }
                        }
                    }
                    let lighting: &Lighting = if live { light_out.read() } else { &own };
                    let lit = lighting.probe_captured.is_some();
                    let out = match spare_out.take().or_else(|| out_tx.take()) {
                        Some(o) => Some(o),
                        None if live => None,
                        None => loop {
                            if let Some(o) = out_tx.take() {
                                break Some(o);
                            }
                            if stop.load(Ordering::Acquire) {
                                break None;
                            }
                            std::thread::sleep(IDLE);
                        },
                    };
                    let Some(mut out) = out else {
                        sink_drops.fetch_add(1, Ordering::Relaxed);
                        cam_rx.recycle(frame);
                        continue;
                    };
                    let t0 = Instant::now();
                    if !lit {
                        // No lighting yet (the probe delivered nothing before the run stopped): the frame
                        // goes out as the camera saw it, counted for the report's warnings.
                        unlit.fetch_add(1, Ordering::Relaxed);
                        out.data.clear();
                        out.data.extend_from_slice(&frame.data);
                    } else if let Err(e) = compositor.composite(
                        method.bundle,
                        &lighting.sums,
                        &frame.data,
                        w,
                        h,
                        &mut out.data,
                    ) {
                        fail(e.into());
                        break;
                    }
                    let t1 = Instant::now();
                    record(&mut comp_h, t1 - t0);
                    let age = if live {
                        lighting
                            .probe_captured
                            .map(|c| t1.saturating_duration_since(c))
                    } else {
                        Some(Duration::from_nanos(
                            frame
                                .timestamp_ns
                                .saturating_sub(lighting.probe_timestamp_ns),
                        ))
                    };
                    if let Some(a) = age {
                        record(&mut age_h, a);
                    }
                    (out.seq, out.timestamp_ns, out.captured) =
                        (frame.seq, frame.timestamp_ns, frame.captured);
                    cam_rx.recycle(frame);
                    if let Err(back) =
                        out_tx.send_or_wait(out, !live, || stop.load(Ordering::Acquire))
                    {
                        if live {
                            sink_drops.fetch_add(1, Ordering::Relaxed);
                            spare_out = Some(back);
                        }
                    }
                }
                out_tx.close();
                let dropped = probe_rx.map_or(0, |r| r.dropped());
                (age_h, comp_h, light_h, dropped)
            });

            // Sink.
            let sinker = s.spawn(|| {
                let _span = tracing::info_span!("sink").entered();
                let _stop = stop_on_panic();
                // Ends the timer loop however this stage ends (a panic included).
                let _done = OnDrop(|| done.store(true, Ordering::Release));
                let mut lat = histogram();
                // The current window's latencies; closed windows are reported (allocated before the
                // loop: ten hours of minutes).
                let mut win = histogram();
                let mut windows: Vec<Window> = Vec::with_capacity(600);
                let mut window_end = started + limits.window;
                let close = |win: &mut hdrhistogram::Histogram<u64>, windows: &mut Vec<Window>| {
                    if !win.is_empty() {
                        windows.push(Window {
                            end_s: started.elapsed().as_secs_f64(),
                            frames: win.len(),
                            latency_p99_ms: Percentiles::of(win).p99,
                        });
                        win.reset();
                    }
                };
                loop {
                    match out_rx.recv() {
                        Some(f) => {
                            if let Err(e) = sink.write(&f) {
                                fail(e.into());
                                break;
                            }
                            frames_out.fetch_add(1, Ordering::Relaxed);
                            let t = started.elapsed().as_nanos() as u64;
                            first_out.fetch_min(t, Ordering::Relaxed);
                            last_out.store(t, Ordering::Relaxed);
                            let l = f.captured.elapsed();
                            record(&mut lat, l);
                            if Instant::now() >= window_end {
                                close(&mut win, &mut windows);
                                window_end += limits.window;
                            }
                            record(&mut win, l);
                            out_rx.recycle(f);
                        }
                        None if out_rx.finished() => break,
                        None => std::thread::sleep(IDLE),
                    }
                }
                close(&mut win, &mut windows);
                done.store(true, Ordering::Release);
                (lat, windows)
            });

            // Timer, and the memory samples (one a second; the start-up level `STARTUP` after the
            // first written frame).
            let mut memory: Option<Memory> = None;
            let mut next_sample = Instant::now();
            while !done.load(Ordering::Acquire) {
                if limits.duration.is_some_and(|d| started.elapsed() >= d) {
                    stop.store(true, Ordering::Release);
                }
                let first = first_out.load(Ordering::Relaxed);
                if first != u64::MAX && Instant::now() >= next_sample {
                    next_sample += Duration::from_secs(1);
                    let since_first = started
                        .elapsed()
                        .saturating_sub(Duration::from_nanos(first));
                    match (&mut memory, rss_kib()) {
                        (None, Some(kib)) if since_first >= STARTUP => {
                            memory = Some(Memory {
                                rss_start_kib: kib,
                                rss_end_kib: kib,
                                rss_max_kib: kib,
                            })
                        }
                        (Some(m), Some(kib)) => {
                            m.rss_end_kib = kib;
                            m.rss_max_kib = m.rss_max_kib.max(kib);
                        }
                        _ => {}
                    }
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            if let (Some(m), Some(kib)) = (&mut memory, rss_kib()) {
                m.rss_end_kib = kib;
                m.rss_max_kib = m.rss_max_kib.max(kib);
            }
            // A stage that panicked is the run's error, naming the stage (before any error it caused).
            let mut panics = Vec::new();
            let mut joined = |stage: &'static str, r: std::thread::Result<()>| {
                if let Err(p) = r {
                    panics.push(PipelineError::StagePanic {
                        stage,
                        message: panic_message(p.as_ref()),
                    });
                }
            };
            joined("camera source", camera_thread.join());
            joined("probe source", probe_thread.join());
            let (light_live, dropped_live) = match lighting.join() {
                Ok(v) => v,
                Err(p) => {
                    joined("lighting", Err(p));
                    (histogram(), 0)
                }
            };
            let (age_h, comp_h, light_h, dropped_lossless) = match compositor.join() {
                Ok(v) => v,
                Err(p) => {
                    joined("compositor", Err(p));
                    (histogram(), histogram(), histogram(), 0)
                }
            };
            let (lat, windows) = match sinker.join() {
                Ok(v) => v,
                Err(p) => {
                    joined("sink", Err(p));
                    (histogram(), Vec::new())
                }
            };
            if let Some(first) = panics.into_iter().next() {
                if let Ok(mut slot) = error.lock() {
                    *slot = Some(first);
                }
            }
            let light = if live { light_live } else { light_h };
            (
                lat,
                age_h,
                light,
                comp_h,
                dropped_live + dropped_lossless,
                memory,
                windows,
            )
        });

    if let Some(e) = error.into_inner().ok().flatten() {
        return Err(e);
    }
    let t_first = first_in.into_inner().ok().flatten().unwrap_or(started);
    let seconds = t_first.elapsed().as_secs_f64().max(1e-9);
    // Rates over the frames' own span: (n − 1) intervals between the first and the last.
    let rate = |n: u64, first_ns: u64, last_ns: u64| {
        if n < 2 || last_ns <= first_ns {
            0.0
        } else {
            (n - 1) as f64 / ((last_ns - first_ns) as f64 * 1e-9)
        }
    };
    let first_in_ns = t_first.duration_since(started).as_nanos() as u64;
    let (lat, age, light, comp) = (latency, age, lighting_ms, composite_ms);
    let (fin, fout, upd) = (
        frames_in.into_inner(),
        frames_out.into_inner(),
        updates.into_inner(),
    );
    let mut warnings = camera.warnings();
    warnings.extend(probe.warnings());
    let n_unlit = unlit.into_inner();
    if n_unlit > 0 {
        warnings.push(format!(
            "no lighting received for {n_unlit} of {fout} frames: they went out as the camera saw them \
             (the probe delivered {upd} usable frames)"
        ));
    }
    let invalid = invalid_sum.into_inner();
    if invalid > 0 {
        warnings.push(format!(
            "{invalid} probe pixels over {upd} lighting updates were non-finite or negative: left \
             out of their cells' means (cells with none left took their neighbours' light)"
        ));
    }
    let age_p = Percentiles::of(&age);
    // A slow probe is not stale lighting: the bound is a second or three update intervals.
    let stale_ms = (STALE_LIGHTING.as_secs_f64() * 1e3).max(3e3 * seconds / upd.max(1) as f64);
    if live && upd > 0 && age_p.p99 > stale_ms {
        warnings.push(format!(
            "stale lighting: p99 age {:.0} ms at a composite, more than {stale_ms:.0} ms (a second or \
             three lighting intervals: the probe or the lighting stage fell behind)",
            age_p.p99
        ));
    }
    for w in &warnings {
        tracing::warn!("{w}");
    }
    Ok(RunReport {
        warnings,
        policy: if live { "live" } else { "lossless" }.into(),
        seconds,
        frames_in: fin,
        frames_out: fout,
        fps_in: rate(fin, first_in_ns, last_in.into_inner()),
        fps_out: rate(fout, first_out.into_inner(), last_out.into_inner()),
        lighting_updates: upd,
        dropped: Dropped {
            camera_source: cam_drops.into_inner(),
            compositor: cam_rx.dropped(),
            probe_source: probe_drops.into_inner(),
            lighting: probe_dropped,
            sink: sink_drops.into_inner(),
        },
        latency_ms: Percentiles::of(&lat),
        lighting_age_ms: age_p,
        lighting_ms: Percentiles::of(&light),
        composite_ms: Percentiles::of(&comp),
        kept_mean: kept_sum.into_inner() as f64 / upd.max(1) as f64,
        estimated_error_mean: error_sum.into_inner() as f64 * 1e-9 / upd.max(1) as f64,
        memory,
        windows,
    })
}
