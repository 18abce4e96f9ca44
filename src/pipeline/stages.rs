//! The stages of a run, one function each (what they share is [`Shared`]). [`super::run`] starts
//! them on threads and joins them; see its module for the shape and the policies.

use super::PipelineError;
use super::link::{IDLE, Receiver, Sender};
use super::report::{Memory, Percentiles, STARTUP, Window, rss_kib};
use super::shared::{OnDrop, Shared, histogram, record};
use super::update::{Lighting, Method, SearchDone, SunLink, SunStageEnds, UpdateState};
use crate::composite::Compositor;
use crate::stream::{CameraSource, ProbeImage, ProbeSource, Sink, VideoFrame};
use hdrhistogram::Histogram;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How long the compositor waits for the first lighting before it composites unlit (pass-through)
/// frames; a probe stream that ends without a frame ends the wait at once.
const FIRST_LIGHTING_TIMEOUT: Duration = Duration::from_secs(30);

/// The camera source's stage: frames into the ring; in live, a frame with no free buffer is read
/// into a private spare and dropped (counted). With `tee` (the light from shadows), a copy of each
/// frame goes to the light input too: in live only when it has a free buffer (the lighting stage
/// takes the newest at its own rate), in lossless every frame.
pub(super) fn camera_stage(
    sh: &Shared,
    camera: &mut dyn CameraSource,
    tx: &mut Sender<VideoFrame>,
    mut tee: Option<&mut Sender<ProbeImage>>,
) {
    let _tee_closer = tee.as_ref().map(|t| t.closer());
    let _span = tracing::info_span!("camera_source").entered();
    let _stop = sh.stop_on_panic();
    let _closer = tx.closer();
    let mut spare = tx.take();
    if sh.live && tee.is_none() {
        // Live with a probe: start capturing once the first lighting is there (or the lighting
        // stage has ended, or the wait timed out), instead of dropping the frames that would
        // pile up while the first update is computed.
        let t0 = Instant::now();
        while !sh.first_lighting.load(Ordering::Acquire)
            && !sh.lighting_ended.load(Ordering::Acquire)
            && !sh.stopped()
            && t0.elapsed() < FIRST_LIGHTING_TIMEOUT
        {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    while !sh.stopped() {
        if sh
            .limits
            .frames
            .is_some_and(|n| sh.frames_in.load(Ordering::Relaxed) >= n)
        {
            break;
        }
        let (mut f, private) = match tx.take() {
            Some(f) => (f, false),
            None if sh.live => match spare.take() {
                Some(f) => (f, true),
                None => break,
            },
            None => {
                tx.wait_for_free(IDLE);
                continue;
            }
        };
        match camera.next(&mut f) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                sh.fail(e.into());
                break;
            }
        }
        sh.last_in.store(
            f.captured.duration_since(sh.started).as_nanos() as u64,
            Ordering::Relaxed,
        );
        if sh.frames_in.fetch_add(1, Ordering::Relaxed) == 0
            && let Ok(mut t) = sh.first_in.lock()
        {
            *t = Some(f.captured);
        }
        if private {
            sh.cam_drops.fetch_add(1, Ordering::Relaxed);
            spare = Some(f);
            continue;
        }
        if let Some(t) = tee.as_deref_mut() {
            tee_frame(sh, &f, t);
        }
        if let Err(back) = tx.send_or_wait(f, !sh.live, || sh.stopped())
            && sh.live
        {
            sh.cam_drops.fetch_add(1, Ordering::Relaxed);
            spare = spare.or(Some(back));
        }
    }
    tx.close();
    if let Some(t) = tee {
        t.close();
    }
}

/// A copy of camera frame `f` into the light input, as an sRGB probe image.
fn tee_frame(sh: &Shared, f: &VideoFrame, t: &mut Sender<ProbeImage>) {
    let mut p = match t.take() {
        Some(p) => p,
        None if sh.live => return,
        None => loop {
            if let Some(p) = t.take() {
                break p;
            }
            if sh.stopped() {
                return;
            }
            t.wait_for_free(IDLE);
        },
    };
    p.seq = f.seq;
    p.timestamp_ns = f.timestamp_ns;
    p.captured = f.captured;
    p.width = f.width;
    p.height = f.height;
    match &mut p.data {
        crate::stream::ProbeData::Srgb8(b) => {
            b.clear();
            b.extend_from_slice(&f.data);
        }
        other => *other = crate::stream::ProbeData::Srgb8(f.data.clone()),
    }
    let _ = t.send_or_wait(p, !sh.live, || sh.stopped());
}

/// The probe source's stage: frames into the ring until the sink ends.
pub(super) fn probe_stage(sh: &Shared, probe: &mut dyn ProbeSource, tx: &mut Sender<ProbeImage>) {
    let _span = tracing::info_span!("probe_source").entered();
    let _stop = sh.stop_on_panic();
    let _closer = tx.closer();
    while !sh.stopped() && !sh.finished() {
        let Some(mut p) = tx.take() else {
            tx.wait_for_free(IDLE);
            continue;
        };
        match probe.next(&mut p) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                sh.fail(e.into());
                break;
            }
        }
        let give_up = || sh.stopped() || sh.finished();
        if tx.send_or_wait(p, !sh.live, give_up).is_err() && sh.live {
            sh.probe_drops.fetch_add(1, Ordering::Relaxed);
        }
    }
    tx.close();
}

/// The lighting stage (live only): the newest probe frame → the newest blend, published to the
/// compositor's latest-value slot. Returns the update times and the probe frames it skipped.
/// The sun stage (`[run] sun`, live): traces the disks the lighting stage asks for, and runs its
/// searches for suns in the shadows (the light from shadows), in the background (seconds; the
/// lighting stage keeps updating meanwhile). Ends when the lighting stage drops its end, or the
/// run finishes.
pub(super) fn sun_stage(sh: &Shared, tracer: crate::sun::SunTracer<'_>, ends: SunStageEnds) {
    let _span = tracing::info_span!("sun").entered();
    let _stop = sh.stop_on_panic();
    // Its own one-thread pool: in rayon's global pool a trace's tasks (seconds of them) would
    // queue the lighting stage's blend behind them; on a thread of its own the operating system
    // shares the cores instead.
    // Below the compositor's priority, as the lighting's pool (`priority.rs`).
    let pool = match super::priority::background_pool("sun", 1) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("the sun stage could not start its thread: {e}");
            return;
        }
    };
    // A trace; false when the lighting stage has gone.
    let trace = |disks: Vec<crate::env::Sun>| {
        let t0 = Instant::now();
        let frames = pool.install(|| tracer.trace(&disks));
        tracing::info!(
            "traced {} sources in {:.2} s",
            disks.len(),
            t0.elapsed().as_secs_f64()
        );
        sh.sun_trace_us
            .fetch_add(t0.elapsed().as_micros() as u64, Ordering::Relaxed);
        ends.results.send(frames).is_ok()
    };
    loop {
        // A trace waiting goes before a search: the disks found are of no use until traced, and
        // a search (seconds) would hold them back.
        if let Ok(disks) = ends.requests.try_recv() {
            if !trace(disks) {
                break;
            }
            continue;
        }
        crossbeam::channel::select! {
            recv(ends.requests) -> msg => {
                let Ok(disks) = msg else { break };
                if !trace(disks) {
                    break;
                }
            }
            recv(ends.searches) -> msg => {
                let Ok(mut r) = msg else { break };
                r.solver.cancel_when(Some(ends.gone.clone()));
                let t0 = Instant::now();
                let est = pool.install(|| {
                    r.solver
                        .estimate_with_suns(&r.linear, tracer.camera, tracer.scene, &r.search)
                });
                r.solver.cancel_when(None);
                let done = SearchDone {
                    solver: r.solver,
                    evaluations: est.sun_evaluations,
                    ms: t0.elapsed().as_secs_f64() * 1e3,
                };
                sh.sun_searches.fetch_add(1, Ordering::Relaxed);
                sh.sun_search_us
                    .fetch_add(t0.elapsed().as_micros() as u64, Ordering::Relaxed);
                if ends.searched.send(done).is_err() {
                    break;
                }
            }
            default(IDLE) => {
                if sh.finished() {
                    break;
                }
            }
        }
    }
}

pub(super) fn lighting_stage(
    sh: &Shared,
    method: &Method<'_>,
    rx: Option<Receiver<ProbeImage>>,
    slot: &mut triple_buffer::Input<Lighting>,
    sun: Option<SunLink>,
) -> (Histogram<u64>, u64) {
    let _span = tracing::info_span!("lighting").entered();
    let _stop = sh.stop_on_panic();
    let mut hist = histogram();
    let Some(mut rx) = rx else {
        sh.lighting_ended.store(true, Ordering::Release);
        return (hist, 0);
    };
    let mut state = method.new_state();
    if let Some(link) = sun {
        state.trace_in_background(link);
    }
    // The updates run on a pool of their own, below the frames' stages (`priority.rs`): an
    // update takes what the camera, compositor and sink leave of the cores. As wide as rayon's
    // global pool; if its threads cannot be made, the updates run there, at the same priority.
    let pool = super::priority::background_pool("lighting", rayon::current_num_threads())
        .inspect_err(|e| {
            tracing::warn!("the lighting stage runs at the compositor's priority: {e}")
        })
        .ok();
    loop {
        match rx.recv_newest() {
            Some(p) => {
                let t0 = Instant::now();
                let light = slot.input_buffer_mut();
                let mut update = || method.update(&p, &mut state, light);
                let done = match &pool {
                    Some(pool) => pool.install(update),
                    None => update(),
                };
                if let Err(e) = done {
                    sh.fail(e);
                    break;
                }
                sh.count_update(slot.input_buffer_mut());
                slot.publish();
                sh.first_lighting.store(true, Ordering::Release);
                record(&mut hist, t0.elapsed());
                rx.recycle(p);
            }
            None if rx.finished() || sh.finished() => break,
            None => rx.wait(IDLE),
        }
    }
    sh.lighting_ended.store(true, Ordering::Release);
    (hist, rx.dropped())
}

/// What the compositor measured.
pub(super) struct CompositorTimes {
    pub(super) age: Histogram<u64>,
    pub(super) composite: Histogram<u64>,
    /// Lighting updates it made itself (lossless).
    pub(super) lighting: Histogram<u64>,
    /// Probe frames it skipped (none: lossless applies every one).
    pub(super) probe_dropped: u64,
    /// The composites' flicker.
    pub(super) flicker: Option<super::flicker::Flicker>,
    /// The camera's tracked gain (`[run] camera_gain = "track"`).
    pub(super) camera_gain: Option<super::report::CameraGain>,
}

/// The lossless compositor's own lighting: what it shows, what its updates keep between them, and
/// a probe frame that is not due yet.
struct OwnLighting {
    lighting: Lighting,
    state: UpdateState,
    pending: Option<ProbeImage>,
}

/// Lossless: apply every probe frame up to the camera frame's time `until_ns` (and the first one in
/// any case), in stream order, into `own`.
fn apply_due_probes(
    sh: &Shared,
    method: &Method<'_>,
    rx: &mut Receiver<ProbeImage>,
    own: &mut OwnLighting,
    until_ns: u64,
    times: &mut Histogram<u64>,
) {
    let OwnLighting {
        lighting: own,
        state,
        pending,
    } = own;
    loop {
        if pending.is_none() {
            *pending = rx.recv();
            if pending.is_none() {
                if rx.finished() || sh.stopped() {
                    return;
                }
                rx.wait(IDLE);
                continue;
            }
        }
        match pending.take() {
            Some(p) if p.timestamp_ns <= until_ns || own.probe_captured.is_none() => {
                let t0 = Instant::now();
                if let Err(e) = method.update(&p, state, own) {
                    sh.fail(e);
                }
                sh.count_update(own);
                record(times, t0.elapsed());
                rx.recycle(p);
            }
            other => {
                *pending = other;
                return;
            }
        }
    }
}

/// Live: wait for the lighting stage's first update (the camera starts with it), until the run
/// stops, the lighting stage ends, or [`FIRST_LIGHTING_TIMEOUT`].
fn wait_for_first_lighting(sh: &Shared, slot: &mut triple_buffer::Output<Lighting>) {
    let t0 = Instant::now();
    while !slot.updated() {
        if sh.stopped()
            || t0.elapsed() > FIRST_LIGHTING_TIMEOUT
            || sh.lighting_ended.load(Ordering::Acquire)
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A buffer for the next output frame: the spare one, or the ring's; live, none when the ring has
/// none free (the frame is dropped); lossless, waiting for one.
fn output_buffer(
    sh: &Shared,
    out_tx: &mut Sender<VideoFrame>,
    spare_out: &mut Option<VideoFrame>,
) -> Option<VideoFrame> {
    match spare_out.take().or_else(|| out_tx.take()) {
        Some(o) => Some(o),
        None if sh.live => None,
        None => loop {
            if let Some(o) = out_tx.take() {
                break Some(o);
            }
            if sh.stopped() {
                break None;
            }
            out_tx.wait_for_free(IDLE);
        },
    }
}

/// What composites each camera frame: the CPU compositor (with the camera's gain tracked, when
/// it is) or the GPU's.
struct FrameCompositor<'a> {
    method: &'a Method<'a>,
    compositor: Compositor,
    gpu: Option<crate::gpu::GpuFrames>,
    exposure: Option<crate::composite::exposure::ExposureTracker>,
    size: (u32, u32),
}

impl<'a> FrameCompositor<'a> {
    fn new(method: &'a Method<'a>, size: (u32, u32)) -> Self {
        let plan = method.plan;
        let gpu = method
            .gpu()
            .map(|g| crate::gpu::GpuFrames::new(g.context(), plan));
        // Tracked and applied when asked; else, with the probe's light, measured: the check that
        // the camera still holds the calibration the probe's light is composited with.
        let exposure = if method.track_exposure && gpu.is_none() {
            Some(crate::composite::exposure::ExposureTracker::new(plan))
        } else if method.measures_exposure() {
            Some(crate::composite::exposure::ExposureTracker::measuring(plan))
        } else {
            None
        };
        Self {
            method,
            compositor: Compositor::default(),
            gpu,
            exposure,
            size,
        }
    }

    /// `frame` composited with `lighting` into `out` (on the CPU, in place: the two buffers are
    /// swapped); before any lighting, `frame` as the camera saw it (counted for the warnings).
    fn composite(
        &mut self,
        sh: &Shared,
        lighting: &Lighting,
        frame: &mut VideoFrame,
        out: &mut VideoFrame,
    ) -> Result<(), PipelineError> {
        let (method, (w, h)) = (self.method, self.size);
        let plan = method.plan;
        if lighting.probe_captured.is_none() {
            // No lighting yet (the probe delivered nothing before the run stopped): the frame
            // goes out as the camera saw it, counted for the report's warnings.
            sh.unlit.fetch_add(1, Ordering::Relaxed);
            out.data.clear();
            out.data.extend_from_slice(&frame.data);
            Ok(())
        } else {
            match self.gpu.as_mut() {
                Some(g) => g
                    .apply(&lighting.gain, lighting.version, &frame.data, &mut out.data)
                    .map_err(PipelineError::from),
                None => {
                    // The camera's buffer goes on as the output and the output's back to the
                    // camera (both rings hold frames of this size): only the active runs are
                    // touched, no copy of the rest.
                    std::mem::swap(&mut frame.data, &mut out.data);
                    let map = match self.exposure.as_mut() {
                        Some(x) if x.applies() => {
                            x.set_lighting(
                                plan,
                                method.bundle,
                                &lighting.sums,
                                &lighting.gain,
                                lighting.version,
                            );
                            x.observe(&out.data)
                        }
                        Some(x) => {
                            // Measured only, on the reference the lighting stage chose.
                            x.set_reference(&lighting.exposure_reference, lighting.version);
                            x.measure(&out.data);
                            &lighting.gain
                        }
                        None => &lighting.gain,
                    };
                    self.compositor
                        .apply_in_place(plan, map, &mut out.data, w, h)
                        .map_err(PipelineError::from)
                }
            }
        }
    }
}

/// The compositor's stage: each camera frame (live: the newest) with the newest lighting (live)
/// or the lighting due at its time (lossless), into the output ring.
#[allow(clippy::too_many_arguments)]
pub(super) fn compositor_stage(
    sh: &Shared,
    method: &Method<'_>,
    cam_rx: &mut Receiver<VideoFrame>,
    mut probe_rx: Option<Receiver<ProbeImage>>,
    slot: &mut triple_buffer::Output<Lighting>,
    out_tx: &mut Sender<VideoFrame>,
    (w, h): (u32, u32),
) -> CompositorTimes {
    let _span = tracing::info_span!("compositor").entered();
    let _stop = sh.stop_on_panic();
    let _closer = out_tx.closer();
    let mut t = CompositorTimes {
        age: histogram(),
        composite: histogram(),
        lighting: histogram(),
        probe_dropped: 0,
        flicker: None,
        camera_gain: None,
    };
    let mut meter = super::flicker::FlickerMeter::default();
    let mut overlay = method
        .overlay
        .then(|| crate::composite::overlay::LiveOverlay::new(method.plan));
    let live = sh.live;
    let mut own = OwnLighting {
        lighting: Lighting::default(),
        state: method.new_state(),
        pending: None,
    };
    let mut frames = FrameCompositor::new(method, (w, h));
    let mut spare_out: Option<VideoFrame> = None;
    if live {
        wait_for_first_lighting(sh, slot);
    }
    loop {
        let frame = if live {
            cam_rx.recv_newest()
        } else {
            cam_rx.recv()
        };
        let Some(mut frame) = frame else {
            if cam_rx.finished() {
                break;
            }
            cam_rx.wait(IDLE);
            continue;
        };
        if let Some(rx) = probe_rx.as_mut().filter(|_| !live) {
            apply_due_probes(
                sh,
                method,
                rx,
                &mut own,
                frame.timestamp_ns,
                &mut t.lighting,
            );
        }
        let lighting: &Lighting = if live { slot.read() } else { &own.lighting };
        let Some(mut out) = output_buffer(sh, out_tx, &mut spare_out) else {
            sh.sink_drops.fetch_add(1, Ordering::Relaxed);
            cam_rx.recycle(frame);
            continue;
        };
        let t0 = Instant::now();
        if let Err(e) = frames.composite(sh, lighting, &mut frame, &mut out) {
            sh.fail(e);
            break;
        }
        let t1 = Instant::now();
        record(&mut t.composite, t1 - t0);
        if lighting.probe_captured.is_some() {
            meter.observe(method.plan, &lighting.gain, &out.data);
            if let Some(o) = &mut overlay {
                let misfit = lighting.fit.as_ref().filter(|f| !f.fits());
                let misfit = misfit.map_or(&[][..], |f| &f.misfit_pixels);
                o.update(&lighting.gain, misfit, lighting.version);
                o.draw(&mut out.data);
            }
        }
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
            record(&mut t.age, a);
        }
        (out.seq, out.timestamp_ns, out.captured) = (frame.seq, frame.timestamp_ns, frame.captured);
        cam_rx.recycle(frame);
        if let Err(back) = out_tx.send_or_wait(out, !live, || sh.stopped())
            && live
        {
            sh.sink_drops.fetch_add(1, Ordering::Relaxed);
            spare_out = Some(back);
        }
    }
    out_tx.close();
    t.probe_dropped = probe_rx.map_or(0, |r| r.dropped());
    t.flicker = meter.flicker();
    t.camera_gain = frames.exposure.and_then(|x| {
        x.range.map(|(min, max)| super::report::CameraGain {
            tracked: x.applies(),
            holds_calibration: x.holds_calibration(),
            longest_drift: x.longest_drift,
            drift_since_frame: x.drift_since,
            last: x.gain(),
            min,
            max,
            estimates: x.estimates,
        })
    });
    t
}

/// The sink's stage: every composited frame out; returns the latency histogram and its windows.
pub(super) fn sink_stage(
    sh: &Shared,
    sink: &mut dyn Sink,
    rx: &mut Receiver<VideoFrame>,
) -> (Histogram<u64>, Vec<Window>) {
    let _span = tracing::info_span!("sink").entered();
    let _stop = sh.stop_on_panic();
    // Ends the timer loop however this stage ends (a panic included).
    let _done = OnDrop(|| sh.done.store(true, Ordering::Release));
    let mut lat = histogram();
    // The current window's latencies; closed windows are reported (allocated before the loop: ten
    // hours of minutes).
    let mut win = histogram();
    let mut windows: Vec<Window> = Vec::with_capacity(600);
    let mut window_end = sh.started + sh.limits.window;
    let close = |win: &mut Histogram<u64>, windows: &mut Vec<Window>| {
        if !win.is_empty() {
            windows.push(Window {
                end_s: sh.started.elapsed().as_secs_f64(),
                frames: win.len(),
                latency_p99_ms: Percentiles::of(win).p99,
            });
            win.reset();
        }
    };
    loop {
        match rx.recv() {
            Some(f) => {
                if let Err(e) = sink.write(&f) {
                    sh.fail(e.into());
                    break;
                }
                sh.frames_out.fetch_add(1, Ordering::Relaxed);
                let t = sh.started.elapsed().as_nanos() as u64;
                sh.first_out.fetch_min(t, Ordering::Relaxed);
                sh.last_out.store(t, Ordering::Relaxed);
                let l = f.captured.elapsed();
                record(&mut lat, l);
                if Instant::now() >= window_end {
                    close(&mut win, &mut windows);
                    window_end += sh.limits.window;
                }
                record(&mut win, l);
                rx.recycle(f);
            }
            None if rx.finished() => break,
            None => rx.wait(IDLE),
        }
    }
    close(&mut win, &mut windows);
    if let Err(e) = sink.finish() {
        sh.fail(e.into());
    }
    sh.done.store(true, Ordering::Release);
    (lat, windows)
}

/// The timer, on the calling thread until the sink ends: stops the run at its duration, and
/// samples memory once a second (the start-up level [`STARTUP`] after the first written frame).
pub(super) fn timer(sh: &Shared) -> Option<Memory> {
    let mut memory: Option<Memory> = None;
    let mut next_sample = Instant::now();
    while !sh.finished() {
        if sh
            .limits
            .duration
            .is_some_and(|d| sh.started.elapsed() >= d)
        {
            sh.stop.store(true, Ordering::Release);
        }
        let first = sh.first_out.load(Ordering::Relaxed);
        if first != u64::MAX && Instant::now() >= next_sample {
            next_sample += Duration::from_secs(1);
            let since_first = sh
                .started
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
    memory
}
