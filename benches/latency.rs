//! Latency of the live pipeline on the demo: 640×480 synthetic camera at 30 fps, probe at 10 fps,
//! null sink, 10 s per row. Prints one table: frame rates, drops, capture → output latency and the
//! age of the lighting used.
//!
//! `cargo bench --bench latency` (the same as `relight run pipelines/demo.toml --duration 10`).
//! Uses the cached demo bundle in `out/bundles/`, baking it first if needed.

use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::eval::synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe};
use relight::pipeline::{Limits, Method, NullSink, Policy, run};
use relight::probe::ProbeSampler;
use relight::prune::{Pruning, cell_energy};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let p = Pipeline::demo().expect("demo");
    let path = p.cache_path();
    eprintln!("demo bundle: {} (baked if missing)", path.display());
    let (bundle, _) = relight::cache::cached(&p, &path, &|_| {}).expect("demo bundle");
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).expect("probe");
    let sampler = ProbeSampler::new(&calib, &p.dome);
    let energy = cell_energy(&bundle);
    let plan = relight::composite::CompositePlan::new(&bundle);
    let day = Arc::new(
        SyntheticDay::new(&p.camera, &p.scene, p.dome.spec().domain, &calib, 16, 20.0)
            .expect("day"),
    );
    println!(
        "{:>28} {:>7} {:>7} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8}",
        "configuration",
        "fps_in",
        "fps_out",
        "dropped",
        "p50 ms",
        "p99 ms",
        "max ms",
        "age p50",
        "age p99"
    );
    for (name, pruning) in [
        (
            "live, 1% error budget",
            Pruning::ErrorBudget { max_error: 0.01 },
        ),
        ("live, all 400 cells", Pruning::None),
    ] {
        let method = Method {
            model: relight::light::LightModel::Pruned(pruning),
            ..Method::plain(&bundle, &sampler, &energy, &plan)
        };
        let r = run(
            &method,
            Box::new(SyntheticCamera::new(day.clone(), 30.0).unwrap()),
            Box::new(SyntheticProbe::new(day.clone(), 10.0).unwrap()),
            Box::new(NullSink),
            Policy::Live,
            Limits {
                duration: Some(Duration::from_secs(10)),
                frames: None,
                ..Default::default()
            },
            2,
        )
        .expect("run");
        let d = r.dropped;
        println!(
            "{name:>28} {:>7.2} {:>7.2} {:>8} {:>8.2} {:>8.2} {:>9.2} {:>9.0} {:>8.0}",
            r.fps_in,
            r.fps_out,
            d.camera_source + d.compositor + d.sink,
            r.latency_ms.p50,
            r.latency_ms.p99,
            r.latency_ms.max,
            r.lighting_age_ms.p50,
            r.lighting_age_ms.p99
        );
    }
}
