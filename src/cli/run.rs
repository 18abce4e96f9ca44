//! `relight run` and `relight record`: the streaming pipeline from a pipeline file.

use super::bake::cached_bundle;
use super::progress;
use anyhow::Context;
use relight::calib::{DEMO_PROBE, ProbeCalib, load_probe, parse_probe};
use relight::config::Pipeline;
use relight::eval::synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe};
use relight::io::{open_v4l2, open_v4l2_output, open_v4l2_probe};
use relight::pipeline::{
    CameraSource, CameraSpec, Limits, Method, NullSink, PngSink, Policy, ProbeImage, ProbeSource,
    ProbeSpec, RawStdoutSink, Recorder, ReplayCamera, ReplayProbe, RunReport, Sink, SinkSpec,
    VideoFrame, run,
};
use relight::probe::ProbeSampler;
use relight::prune::cell_energy;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Keyframes of the synthetic day.
const DAY_KEYFRAMES: usize = 16;

fn probe_calib(p: &Pipeline) -> anyhow::Result<ProbeCalib> {
    Ok(match &p.file.run.probe_calib {
        Some(f) => load_probe(&p.path.parent().unwrap_or(Path::new(".")).join(f))?,
        None => parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml"))?,
    })
}

fn relative(p: &Pipeline, f: &Path) -> PathBuf {
    p.path.parent().unwrap_or(Path::new(".")).join(f)
}

fn sources(
    p: &Pipeline,
    calib: &ProbeCalib,
) -> anyhow::Result<(Box<dyn CameraSource>, Box<dyn ProbeSource>)> {
    let run = &p.file.run;
    let needs_day = matches!(run.camera, CameraSpec::Synthetic { .. })
        || matches!(run.probe, ProbeSpec::Synthetic { .. });
    let day = if needs_day {
        eprintln!("rendering {DAY_KEYFRAMES} keyframes of the synthetic day ...");
        Some(Arc::new(SyntheticDay::new(
            &p.camera,
            &p.scene,
            p.dome.spec().domain,
            calib,
            DAY_KEYFRAMES,
            run.day_period_s,
        )?))
    } else {
        None
    };
    let camera: Box<dyn CameraSource> = match &run.camera {
        CameraSpec::Synthetic { fps } => Box::new(SyntheticCamera::new(
            day.clone().context("synthetic day")?,
            *fps,
        )?),
        CameraSpec::Replay { path, pace, looped } => {
            Box::new(ReplayCamera::open(&relative(p, path), *pace, *looped)?)
        }
        CameraSpec::V4l2 {
            device,
            format,
            width,
            height,
            fps,
        } => open_v4l2(device, *format, *width, *height, *fps)?,
    };
    let probe: Box<dyn ProbeSource> = match &run.probe {
        ProbeSpec::Synthetic { fps } => {
            Box::new(SyntheticProbe::new(day.context("synthetic day")?, *fps)?)
        }
        ProbeSpec::Replay { path, pace, looped } => {
            Box::new(ReplayProbe::open(&relative(p, path), *pace, *looped)?)
        }
        ProbeSpec::V4l2 {
            device,
            format,
            width,
            height,
            fps,
            exposure_100us,
        } => open_v4l2_probe(device, *format, *width, *height, *fps, *exposure_100us)?,
    };
    let (cw, ch) = camera.size();
    if (cw, ch) != p.camera.size() {
        let from = match &run.camera {
            CameraSpec::Synthetic { .. } => "the synthetic camera".to_string(),
            CameraSpec::Replay { path, .. } => {
                relative(p, path).join("camera.rlr").display().to_string()
            }
            CameraSpec::V4l2 { device, .. } => device.clone(),
        };
        anyhow::bail!(
            "camera {from} delivers {cw}x{ch} but {} is calibrated for {}x{}",
            p.path.display(),
            p.camera.size().0,
            p.camera.size().1
        );
    }
    let (pw, ph) = probe.size();
    if (pw, ph) != (calib.lens.width, calib.lens.height) {
        let from = match &run.probe {
            ProbeSpec::Synthetic { .. } => "the synthetic probe".to_string(),
            ProbeSpec::Replay { path, .. } => {
                relative(p, path).join("probe.rlr").display().to_string()
            }
            ProbeSpec::V4l2 { device, .. } => device.clone(),
        };
        let calib_file = match &run.probe_calib {
            Some(f) => relative(p, f).display().to_string(),
            None => "calib/demo-probe.toml (the default)".to_string(),
        };
        anyhow::bail!(
            "probe {from} delivers {pw}x{ph} but its calibration {calib_file} is for {}x{}",
            calib.lens.width,
            calib.lens.height
        );
    }
    Ok((camera, probe))
}

fn sink(spec: &SinkSpec, size: (u32, u32)) -> anyhow::Result<Box<dyn Sink>> {
    Ok(match spec {
        SinkSpec::Null => Box::new(NullSink),
        SinkSpec::Png { dir } => Box::new(PngSink::new(dir)?),
        SinkSpec::Exr { dir } => Box::new(relight::pipeline::ExrSink::new(dir)?),
        SinkSpec::RawStdout => Box::new(RawStdoutSink::default()),
        SinkSpec::V4l2 { device } => open_v4l2_output(device, size.0, size.1)?,
    })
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
}

/// Run a pipeline file.
pub fn run_pipeline(args: &RunArgs) -> anyhow::Result<RunReport> {
    let p = Pipeline::load(&args.pipeline)?;
    let stem = args
        .pipeline
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string();
    let bundle = cached_bundle(&p, &p.cache_path())
        .with_context(|| format!("preparing the bundle for {stem}"))?;
    let calib = probe_calib(&p)?;
    let cut = relight::light::check_cut(&bundle, p.file.run.cut)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.pipeline.display()))?;
    eprintln!(
        "{}",
        relight::light::describe(&bundle, p.file.run.pruning, cut)
    );
    let sampler = ProbeSampler::new(&calib, relight::light::sampling_dome(&bundle));
    let energy = cell_energy(&bundle);
    let variation = relight::cut::fine_variation(&bundle);
    if p.file.run.ambient_fill && bundle.nested().is_some() {
        anyhow::bail!(
            "{}: [run] ambient_fill = true applies to flat bundles, but this one is nested (its cut \
             already carries the cells it does not blend in their parents); remove ambient_fill",
            args.pipeline.display()
        );
    }
    let fill = p.file.run.ambient_fill.then(|| {
        eprintln!("light: ambient fill of the cells pruning drops (one unit frame, blended once)");
        relight::blend::ambient::AmbientFill::new(&bundle)
    });
    let (camera, probe) = sources(&p, &calib)?;
    let method = Method {
        bundle: &bundle,
        sampler: &sampler,
        energy: &energy,
        variation: &variation,
        pruning: p.file.run.pruning,
        cut,
        fill: fill.as_ref(),
    };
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
        sink(&p.file.run.sink, p.camera.size())?,
        policy,
        limits,
        p.file.run.ring,
    )?;
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    eprintln!(
        "{}: {} frames in, {} out over {:.1} s ({:.1} / {:.1} fps); latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; \
         lighting age p50 {:.0} ms; {} lighting updates, {:.0} sources blended (declared error {:.2} %); dropped {:?}",
        report.policy,
        report.frames_in,
        report.frames_out,
        report.seconds,
        report.fps_in,
        report.fps_out,
        report.latency_ms.p50,
        report.latency_ms.p99,
        report.latency_ms.max,
        report.lighting_age_ms.p50,
        report.lighting_updates,
        report.kept_mean,
        100.0 * report.estimated_error_mean,
        report.dropped
    );
    if let Some(m) = report.memory {
        let p99: Vec<String> = report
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
            args.window,
            p99.join(", ")
        );
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(report)
}

/// Record the pipeline's camera and probe streams into `dir` until Ctrl-C, `duration` or `frames`.
pub fn record(
    pipeline: &Path,
    dir: &Path,
    duration: Option<f64>,
    frames: Option<u64>,
) -> anyhow::Result<()> {
    let p = Pipeline::load(pipeline)?;
    let calib = probe_calib(&p)?;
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
