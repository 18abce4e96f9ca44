//! `relight run` and `relight record`: the streaming pipeline from a pipeline file.

use super::bake::cached_bundle;
use super::progress;
use anyhow::Context;
use relight::calib::ProbeCalib;
use relight::config::Pipeline;
use relight::pipeline::{
    CameraSource, Limits, Method, Policy, ProbeImage, ProbeSource, Recorder, RunReport, VideoFrame,
    run,
};
use relight::probe::ProbeSampler;
use relight::prune::cell_energy;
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
    let stem = args
        .pipeline
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string();
    let bundle = cached_bundle(&p, &p.cache_path())
        .with_context(|| format!("preparing the bundle for {stem}"))?;
    let calib = relight::assemble::probe_calib(&p)?;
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
    if let Some(t) = p.file.run.temporal {
        eprintln!(
            "light: temporal reuse, the changed cells blended onto the last blend, changes worth \
             {:.2} % of the light left stale, a full blend every {} updates",
            100.0 * t.max_error,
            t.refresh_every
        );
    }
    let shadows = match p.file.run.light.shadow_settings() {
        None => None,
        Some(settings) => {
            let t0 = Instant::now();
            let light = relight::assemble::shadow_light(&p, &bundle, settings)?;
            eprintln!(
                "{}; observed in {:.1} s; the probe is not used",
                relight::assemble::describe_shadow_light(&light),
                t0.elapsed().as_secs_f64()
            );
            Some(light)
        }
    };
    let backend = args.backend.unwrap_or(p.file.run.backend);
    if backend != relight::gpu::Backend::Cpu && (fill.is_some() || p.file.run.temporal.is_some()) {
        anyhow::bail!(
            "{}: --backend {backend:?} runs the plain blend; temporal reuse and ambient_fill are \
             CPU-only (remove them or use --backend cpu)",
            args.pipeline.display()
        );
    }
    let plan = relight::composite::CompositePlan::new(&bundle);
    let gpu = match relight::gpu::GpuContext::new(backend)? {
        Some(ctx) => {
            let t0 = Instant::now();
            let g = relight::gpu::GpuLighting::new(&ctx, &bundle, &plan)?;
            eprintln!(
                "backend: GPU {}; bundle uploaded ({:.0} MB in {} bindings, {:.1} s)",
                ctx.describe(),
                g.uploaded_bytes as f64 / 1e6,
                g.chunks,
                t0.elapsed().as_secs_f64()
            );
            Some(g)
        }
        None if backend == relight::gpu::Backend::Auto => {
            eprintln!("backend: auto found no hardware GPU adapter; running on the CPU cores");
            None
        }
        None => None,
    };
    let sun = match p.file.run.sun {
        None => None,
        Some(settings) => {
            settings
                .check()
                .map_err(|why| anyhow::anyhow!("{}: {why}", args.pipeline.display()))?;
            if fill.is_some() || p.file.run.temporal.is_some() || shadows.is_some() {
                anyhow::bail!(
                    "{}: [run] sun runs with the probe's light and the plain blend (CPU or GPU): \
                     not with ambient_fill, temporal or the light from shadows",
                    args.pipeline.display()
                );
            }
            eprintln!(
                "sun: the probe's dominant small sources (up to {}) as disks of their own, traced \
                 again when one moves {}°",
                settings.max_sources, settings.retrace_deg
            );
            Some(relight::sun::SunLight {
                detector: relight::sun::SunDetector::new(&calib, relight::sun::SunRule::default()),
                tracer: relight::sun::SunTracer {
                    camera: &p.camera,
                    scene: &p.scene,
                    bundle: &bundle,
                    side: settings.side,
                },
                settings,
            })
        }
    };
    let harmonics = relight::assemble::object_harmonics(&p, &bundle)?;
    if let Some(h) = &harmonics {
        if gpu.is_some() {
            anyhow::bail!(
                "{}: [object] harmonics relights the object on the CPU: not with --backend gpu",
                args.pipeline.display()
            );
        }
        eprintln!(
            "object: relit from {} harmonic images (band {}, window {}) of {}; the bundle gives \
             its shadows",
            relight::harmonics::harmonic_count(h.band()),
            h.band(),
            p.file.object.window.name(),
            p.harmonics_path().unwrap_or_default().display()
        );
    }
    let (camera, probe) = sources(&p, &calib)?;
    let method = Method {
        bundle: &bundle,
        sampler: &sampler,
        energy: &energy,
        variation: &variation,
        pruning: p.file.run.pruning,
        cut,
        fill: fill.as_ref(),
        temporal: p.file.run.temporal,
        shadows: shadows.as_ref(),
        plan: &plan,
        gpu: gpu.as_ref(),
        sun: sun.as_ref(),
        light_filter: p.file.run.light_filter,
        overlay: args.overlay,
        harmonics: harmonics.as_ref(),
        track_exposure: p.file.run.camera_gain == relight::pipeline::CameraGainMode::Track,
    };
    if method.track_exposure {
        if method.gpu.is_some() {
            anyhow::bail!(
                "{}: [run] camera_gain = \"track\" scales the object's pixels on the CPU \
                 compositor: not with --backend gpu",
                args.pipeline.display()
            );
        }
        eprintln!(
            "camera gain: tracked from the unshadowed scene, the object's pixels following it"
        );
    }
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
        relight::assemble::sink(&p.file.run.sink, p.camera.size())?,
        policy,
        limits,
        p.file.run.ring,
    )?;
    if p.file.run.sun.is_some() {
        eprintln!(
            "sun: {:.2} sources per update as disks of their own; their frames traced {} times \
             ({:.1} s in the background)",
            report.sun_sources_mean, report.sun_traces, report.sun_trace_seconds
        );
    }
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
    eprintln!(
        "camera: {}; probe: {}",
        report.camera_source, report.probe_source
    );
    if let Some(g) = report.camera_gain {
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
    if let Some(f) = report.flicker {
        eprintln!(
            "flicker: {:.3} % in the shadows ({} pixels), {:.3} % on the object ({} pixels) over \
             {} frames (the relative temporal standard deviation of their mean; under a moving \
             sky it holds the sky's change)",
            f.shadow_pct, f.shadow_pixels, f.object_pct, f.object_pixels, f.frames
        );
    }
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
    if let Some(s) = &report.shadows {
        eprintln!(
            "shadows: {} solves ({} unobservable: the last good light kept), solve p50 {:.1} ms, \
             residual {:.2} %, {:.1} effective parameters",
            s.solves,
            s.unobservable,
            s.solve_ms_p50,
            100.0 * s.residual_mean,
            s.effective_parameters_mean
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
