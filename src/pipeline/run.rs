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
//!
//! Each stage is one function of `stages.rs`, a lighting update one call of `update.rs`; [`run`]
//! makes the links, starts the stages on scoped threads, times the run on the calling thread, joins
//! them and summarizes (`report.rs`); what the stages share is `shared.rs`.

use super::link::link;
use super::report::{Histograms, RunReport, summarize};
use super::shared::{Limits, Shared, histogram};
use super::stages::{
    CompositorTimes, camera_stage, compositor_stage, lighting_stage, probe_stage, sink_stage,
    sun_stage, timer,
};
use super::update::{Lighting, Method, sun_link};
use super::{PipelineError, Policy};
use crate::stream::{CameraSource, ProbeImage, ProbeSource, Sink, VideoFrame};

/// The text of a panic's payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

/// The joined result of a stage, or its panic as the run's error (the first panic wins over any
/// error it caused in the other stages).
fn joined<T>(
    stage: &'static str,
    r: std::thread::Result<T>,
    panic: &mut Option<PipelineError>,
) -> Option<T> {
    match r {
        Ok(v) => Some(v),
        Err(p) => {
            panic.get_or_insert(PipelineError::StagePanic {
                stage,
                message: panic_message(p.as_ref()),
            });
            None
        }
    }
}

/// The lighting stage's triple buffer: live, three lightings at the bundle's sizes
/// ([`Method::presized_lighting`]), so that no update faults in a fresh buffer; lossless, empty
/// ones (the compositor applies the probe frames into its own). Either way the blend is prepared
/// for the run's many updates first ([`Method::prepare_blend`]).
fn lighting_buffer(
    method: &Method<'_>,
    live: bool,
) -> (
    triple_buffer::Input<Lighting>,
    triple_buffer::Output<Lighting>,
) {
    method.prepare_blend();
    let first = if live {
        method.presized_lighting()
    } else {
        Lighting::default()
    };
    triple_buffer::TripleBuffer::new(&first).split()
}

/// Run the stages until a source ends or a limit is reached.
///
/// # Errors
/// The first error of any stage (a source, the probe sampler, the compositor, the sink), or the
/// first stage that panicked.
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
    // The light input: the probe's frames, or copies of the camera's (the light from shadows).
    let shadows = method.reads_camera();
    let (pw, ph) = if shadows { (w, h) } else { probe.size() };
    let (mut cam_tx, mut cam_rx) = link(ring, 3, || VideoFrame::new(w, h));
    let (mut probe_tx, probe_rx) = link(ring, 3, || ProbeImage::new(pw, ph));
    let (tee, probe_tx) = if shadows {
        (Some(&mut probe_tx), None)
    } else {
        (None, Some(&mut probe_tx))
    };
    let (mut out_tx, mut out_rx) = link(ring, 3, || VideoFrame::new(w, h));
    let (mut light_in, mut light_out) = lighting_buffer(method, live);
    let sh = Shared::new(live, limits);
    // Live: a lighting stage of its own; lossless: the compositor applies probe frames itself.
    let (lighting_rx, compositor_rx) = if live {
        (Some(probe_rx), None)
    } else {
        (None, Some(probe_rx))
    };

    let mut panic = None;
    let (light_live, comp, (lat, windows), memory) = std::thread::scope(|s| {
        let sh = &sh;
        let (cam, cam_tx) = (camera.as_mut(), &mut cam_tx);
        let camera_thread = s.spawn(move || camera_stage(sh, cam, cam_tx, tee));
        let probe_source = probe.as_mut();
        let probe_thread = s.spawn(move || {
            if let Some(tx) = probe_tx {
                probe_stage(sh, probe_source, tx);
            }
        });
        // The sun's background stage (live runs with `[run] sun`).
        let (sun_link, sun_thread) = match (method.sun(), lighting_rx.is_some()) {
            (Some(light), true) => {
                let (link, ends) = sun_link();
                let tracer = light.tracer;
                let t = s.spawn(move || sun_stage(sh, tracer, ends));
                (Some(link), Some(t))
            }
            _ => (None, None),
        };
        let lighting =
            s.spawn(move || lighting_stage(sh, method, lighting_rx, &mut light_in, sun_link));
        let compositor = s.spawn(|| {
            compositor_stage(
                sh,
                method,
                &mut cam_rx,
                compositor_rx,
                &mut light_out,
                &mut out_tx,
                (w, h),
            )
        });
        let sinker = s.spawn(|| sink_stage(sh, sink.as_mut(), &mut out_rx));
        let memory = timer(sh);
        joined("camera source", camera_thread.join(), &mut panic);
        joined("probe source", probe_thread.join(), &mut panic);
        let light_live =
            joined("lighting", lighting.join(), &mut panic).unwrap_or_else(|| (histogram(), 0));
        if let Some(t) = sun_thread {
            joined("sun", t.join(), &mut panic);
        }
        let comp = joined("compositor", compositor.join(), &mut panic).unwrap_or_else(|| {
            CompositorTimes {
                age: histogram(),
                composite: histogram(),
                lighting: histogram(),
                probe_dropped: 0,
                flicker: None,
                camera_gain: None,
            }
        });
        let sunk =
            joined("sink", sinker.join(), &mut panic).unwrap_or_else(|| (histogram(), Vec::new()));
        (light_live, comp, sunk, memory)
    });
    if let Some(e) = panic.or_else(|| sh.error.lock().ok().and_then(|mut e| e.take())) {
        return Err(e);
    }
    let mut warnings = camera.warnings();
    warnings.extend(probe.warnings());
    let (light, probe_dropped) = if live {
        (light_live.0, light_live.1 + comp.probe_dropped)
    } else {
        (comp.lighting, light_live.1 + comp.probe_dropped)
    };
    let mut report = summarize(
        &sh,
        warnings,
        Histograms {
            latency: lat,
            age: comp.age,
            lighting: light,
            composite: comp.composite,
        },
        probe_dropped,
        cam_rx.dropped(),
        memory,
        windows,
    );
    report.flicker = comp.flicker;
    report.camera_gain = comp.camera_gain;
    if let Some(g) = report.camera_gain.filter(|g| !g.holds_calibration) {
        let w = format!(
            "the camera's gain against the probe's light, read from the scene the object leaves \
             unshadowed, was more than {:.0} % from the calibration's 1 for {} frames in a row \
             from frame {} on (it ranged from [{:.3}, {:.3}, {:.3}] to [{:.3}, {:.3}, {:.3}], red, \
             green, blue): the camera's exposure or white balance changed, the probe's exposure \
             did, or the probe clips the sun (an 8-bit probe: bracket its exposures or use \
             HDR){}",
            100.0 * crate::composite::exposure::GAIN_DRIFT,
            g.longest_drift,
            g.drift_since_frame.unwrap_or(0),
            g.min[0],
            g.min[1],
            g.min[2],
            g.max[0],
            g.max[1],
            g.max[2],
            if g.tracked {
                " (tracked: the object followed it)"
            } else {
                "; the object kept the calibrated exposure ([run] camera_gain = \"track\" follows \
                 the camera)"
            }
        );
        tracing::warn!("{w}");
        report.warnings.push(w);
    }
    report.camera_source = camera.describe();
    report.probe_source = probe.describe();
    report.backend = match method.gpu() {
        Some(g) => format!("gpu: {}", g.context().describe()),
        None => "cpu".into(),
    };
    Ok(report)
}
