//! `relight bench flicker`: the composite's flicker under a static sky with the synthetic sources'
//! sensor noise, with and without the light filter; its step response; and the camera's own noise
//! through the composite.

use super::bake::cached_bundle;
use anyhow::Context;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::demo::small_demo_text;
use relight::eval::flicker::{FlickerRow, FlickerSetup, run as run_once};
use relight::eval::synthetic::SyntheticDay;
use relight::probe::ProbeSampler;
use relight::probe::filter::LightFilterSpec;
use relight::prune::cell_energy;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What `relight bench flicker` was asked.
#[derive(Debug, clap::Args)]
pub struct FlickerArgs {
    /// Pipeline file (its camera, scene and dome; a flat dome). Default: the embedded demo
    /// (640x480; 160x120 with --quick).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// The 160x120 demo and shorter runs.
    #[arg(long)]
    pub quick: bool,
    /// Seconds of each static run (the step runs take half).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Light filter windows to compare (1: off), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,8")]
    pub windows: Vec<u32>,
    /// Sensor noise level of both sources (1: the stated sensor's).
    #[arg(long, default_value_t = 1.0)]
    pub noise: f32,
    /// Step factors of the sun's light in the probe (a cloud over it: 0.5; it comes out: 2),
    /// comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0.5,2")]
    pub steps: Vec<f32>,
    /// Write the rows as a JSON list here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Run the bench; prints the table.
pub fn run(args: &FlickerArgs) -> anyhow::Result<Vec<FlickerRow>> {
    super::check::outputs(args.json.as_deref(), None)?;
    let (text, origin) = match &args.pipeline {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.clone(),
        ),
        None if args.quick => (small_demo_text(), PathBuf::from("small-demo.toml")),
        None => (
            relight::demo::DEMO_PIPELINE.to_string(),
            PathBuf::from("demo.toml"),
        ),
    };
    if args.windows.is_empty() || args.windows.contains(&0) {
        anyhow::bail!("--windows: give windows of at least 1 (1 is no filter), e.g. 1,8");
    }
    let seconds = args.seconds.unwrap_or(if args.quick { 6.0 } else { 12.0 });
    if !(seconds.is_finite() && (3.0..=3600.0).contains(&seconds)) {
        anyhow::bail!(
            "--seconds must be in 3..=3600 (the first second is the filter's warm-up), got {seconds}"
        );
    }
    let p = Pipeline::from_str(&text, &origin)?;
    if p.file.bake.fine_split.is_some() {
        anyhow::bail!(
            "{}: the flicker bench runs a flat bundle (no [bake] fine_split)",
            origin.display()
        );
    }
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml"))?;
    let sampler = ProbeSampler::new(&calib, &p.dome);
    let energy = cell_energy(&bundle);
    let plan = relight::composite::CompositePlan::new(&bundle);
    eprintln!("rendering the static day (2 keyframes) ...");
    // A day that stands still: keyframe 0 for the next 10⁴ s.
    let day = Arc::new(SyntheticDay::new(
        &p.camera,
        &p.scene,
        p.dome.spec().domain,
        &calib,
        2,
        1e7,
    )?);
    let setup = FlickerSetup {
        method: relight::pipeline::Method {
            light_filter: LightFilterSpec::default(),
            ..relight::pipeline::Method::plain(&bundle, &sampler, &energy, &plan)
        },
        day,
    };
    let mut rows = Vec::new();
    for &w in &args.windows {
        eprintln!("static sky, light filter window {w} ({seconds} s) ...");
        rows.push(run_once(&setup, w, args.noise, None, seconds)?);
        for &f in &args.steps {
            eprintln!("step x{f}, light filter window {w} ...");
            let at = 0.5 * seconds / 2.0;
            rows.push(run_once(
                &setup,
                w,
                args.noise,
                Some((at, f)),
                seconds / 2.0,
            )?);
        }
    }
    print_table(&rows);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(rows)
}

fn print_table(rows: &[FlickerRow]) {
    println!(
        "| sky | filter window | noise | shadow flicker % | object flicker % | step response ms | overshoot % | ground noise, composite / camera (codes) | frames | dropped |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let opt = |v: Option<f64>, d: usize| v.map_or("–".to_string(), |v| format!("{v:.d$}"));
    for r in rows {
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.3} / {:.3} | {} | {} |",
            r.sky,
            r.window,
            r.noise,
            opt(r.flicker.map(|f| f.shadow_pct), 3),
            opt(r.flicker.map(|f| f.object_pct), 3),
            opt(r.step_response_ms, 0),
            opt(r.overshoot.map(|o| 100.0 * o), 2),
            r.ground_noise_codes.0,
            r.ground_noise_codes.1,
            r.frames,
            r.dropped
        );
    }
}
