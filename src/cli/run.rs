//! `relight run` and `relight record`: the streaming pipeline from a pipeline file.

use super::bake::cached_bundle;
use super::progress;
use anyhow::Context;
use relight::assemble::RunParts;
use relight::calib::ProbeCalib;
use relight::config::Pipeline;
use relight::pipeline::{
    CameraSource, Limits, Policy, ProbeImage, ProbeSource, Recorder, RunReport, VideoFrame, run,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn sources(
    p: &Pipeline,
    calib: &ProbeCalib,
) -> anyhow::Result<(Box<dyn CameraSource>, Box<dyn ProbeSource>)> {
    Ok(relight::assemble::sources(p, calib, &|m| eprintln!("{m}"))?)
}

/// Options of `relight run`.
pub struct RunArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Stop after this many seconds.
    pub duration: Option<f64>,
    /// Stop after this many camera frames.
    pub frames: Option<u64>,
    /// Write the report here as JSON.
    pub report: Option<PathBuf>,
    /// Override the policy.
    pub policy: Option<Policy>,
    /// Seconds per latency window of the report.
    pub window: f64,
    /// Override the backend.
    pub backend: Option<relight::gpu::Backend>,
    /// Draw the silhouette and the shadow's outline on the output.
    pub overlay: bool,
}

/// Run a pipeline file.
pub fn run_pipeline(args: &RunArgs) -> anyhow::Result<RunReport> {
    let p = Pipeline::load(&args.pipeline)?;
    let mode = p.mode(args.backend).map_err(anyhow::Error::msg)?;
    let stem = args
        .pipeline
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string();
    // Everything that can be wrong without the bundle is opened first (the report's path, the
    // albedo map, the probe's calibration, the sources and the sink): a wrong device or file
    // fails before minutes of baking.
    if let Some(path) = &args.report {
        super::check::output_file("--report", path)?;
    }
    super::check::pipeline_inputs(&p)?;
    let calib = relight::assemble::probe_calib(&p)?;
    let (camera, probe) = sources(&p, &calib)?;
    let sink = relight::assemble::sink(&p.file.run.sink, p.camera.size())?;
    let bundle = cached_bundle(&p, &p.cache_path())
        .with_context(|| format!("preparing the bundle for {stem}"))?;
    let parts = RunParts::new(&p, &bundle, &calib, mode, &|m| eprintln!("{m}"))?;
    let method = parts.method(args.overlay);
    let limits = Limits {
        duration: args.duration.map(Duration::from_secs_f64),
        frames: args.frames,
        window: Duration::from_secs_f64(args.window),
    };
    let policy = args.policy.unwrap_or(p.file.run.policy);
    let report = run(
        &method,
        camera,
        probe,
        sink,
        policy,
        limits,
        p.file.run.ring,
    )?;
    if parts.has_sun() {
        eprintln!(
            "sun: {:.2} sources per update as disks of their own; their frames traced {} times \
             ({:.1} s in the background)",
            report.sun_sources_mean, report.sun_traces, report.sun_trace_seconds
        );
        if report.sun_searches > 0 {
            eprintln!(
                "sun: searched the shadows for them {} times in the background ({:.1} s)",
                report.sun_searches, report.sun_search_seconds
            );
        }
    }
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    print_report(&report, args.window);
    Ok(report)
}

/// The run's summary on standard error, `window` the seconds of each latency window.
fn print_report(r: &RunReport, window: f64) {
    eprintln!(
        "{}: {} frames in, {} out over {:.1} s ({:.1} / {:.1} fps); latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; \
         lighting age p50 {:.0} ms; {} lighting updates, {:.0} sources blended (declared error {:.2} %); dropped {:?}",
        r.policy,
        r.frames_in,
        r.frames_out,
        r.seconds,
        r.fps_in,
        r.fps_out,
        r.latency_ms.p50,
        r.latency_ms.p99,
        r.latency_ms.max,
        r.lighting_age_ms.p50,
        r.lighting_updates,
        r.kept_mean,
        100.0 * r.estimated_error_mean,
        r.dropped
    );
    eprintln!("camera: {}; probe: {}", r.camera_source, r.probe_source);
    if let Some(g) = r.camera_gain {
        eprintln!(
            "camera gain: last [{:.3}, {:.3}, {:.3}], from [{:.3}, {:.3}, {:.3}] to [{:.3}, {:.3}, \
             {:.3}] over {} frames",
            g.last[0],
            g.last[1],
            g.last[2],
            g.min[0],
            g.min[1],
            g.min[2],
            g.max[0],
            g.max[1],
            g.max[2],
            g.estimates
        );
    }
    if let Some(f) = r.flicker {
        eprintln!(
            "flicker: {:.3} % in the shadows ({} pixels), {:.3} % on the object ({} pixels) over \
             {} frames (the relative temporal standard deviation of their mean; under a moving \
             sky it holds the sky's change)",
            f.shadow_pct, f.shadow_pixels, f.object_pct, f.object_pixels, f.frames
        );
    }
    if let Some(m) = r.memory {
        let p99: Vec<String> = r
            .windows
            .iter()
            .map(|w| format!("{:.1}", w.latency_p99_ms))
            .collect();
        eprintln!(
            "memory: RSS {:.1} MiB after start-up, {:.1} MiB at the end ({:+.2} MiB), max {:.1} MiB; \
             p99 latency per {:.0} s window (ms): [{}]",
            m.rss_start_kib as f64 / 1024.0,
            m.rss_end_kib as f64 / 1024.0,
            (m.rss_end_kib as f64 - m.rss_start_kib as f64) / 1024.0,
            m.rss_max_kib as f64 / 1024.0,
            window,
            p99.join(", ")
        );
    }
    if let Some(s) = &r.shadows {
        eprintln!(
            "shadows: {} solves ({} unobservable: the last good light kept), solve p50 {:.1} ms, \
             residual {:.2} %, {:.1} effective parameters, condition number {:.3e}; {} frames \
             did not fit the modelled scene",
            s.solves,
            s.unobservable,
            s.solve_ms_p50,
            100.0 * s.residual_mean,
            s.effective_parameters_mean,
            s.condition_mean,
            s.misfit_solves
        );
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
}

/// Record the pipeline's camera and probe streams into `dir` until Ctrl-C, `duration` or `frames`.
pub fn record(
    pipeline: &Path,
    dir: &Path,
    duration: Option<f64>,
    frames: Option<u64>,
) -> anyhow::Result<()> {
    let p = Pipeline::load(pipeline)?;
    let calib = relight::assemble::probe_calib(&p)?;
    let (mut camera, mut probe) = sources(&p, &calib)?;
    let mut rec = Recorder::create(dir, camera.size(), probe.size())?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Release))
        .context("installing the Ctrl-C handler")?;
    let start = Instant::now();
    let over = |n: u64| {
        stop.load(Ordering::Acquire)
            || duration.is_some_and(|d| start.elapsed().as_secs_f64() >= d)
            || frames.is_some_and(|f| n >= f)
    };
    let (w, h) = camera.size();
    let (pw, ph) = probe.size();
    let bar = progress::rows("record", frames.unwrap_or(0));
    std::thread::scope(|sc| -> anyhow::Result<()> {
        let (tx, rx) = crossbeam::channel::bounded::<ProbeImage>(4);
        let over = &over;
        let probe_thread = sc.spawn(move || -> anyhow::Result<u64> {
            let mut n = 0;
            let mut img = ProbeImage::new(pw, ph);
            while !over(0) && probe.next(&mut img)? {
                if tx.send(img.clone()).is_err() {
                    break;
                }
                n += 1;
            }
            Ok(n)
        });
        let mut frame = VideoFrame::new(w, h);
        let mut n = 0;
        while !over(n) && camera.next(&mut frame)? {
            rec.camera(&frame)?;
            while let Ok(img) = rx.try_recv() {
                rec.probe(&img)?;
            }
            n += 1;
            bar.set_position(n);
        }
        drop(rx);
        let probes = probe_thread
            .join()
            .map_err(|_| anyhow::anyhow!("probe thread panicked"))??;
        bar.finish_and_clear();
        eprintln!(
            "recorded {} camera and {} probe frames ({probes} captured) into {}",
            rec.camera.frames(),
            rec.probe.frames(),
            dir.display()
        );
        Ok(())
    })
}
