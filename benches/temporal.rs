//! Temporal reuse on the demo's sky sequence: mean cost of a lighting update, full blend against the
//! incremental one, on the same weights in the same run.
//!
//! `cargo bench --bench temporal`. 96 probe frames of the synthetic day (bracketed-HDR probe with
//! sensor noise), all 400 cells kept; prints one table.

use relight::blend::temporal::{TemporalBlend, TemporalSettings};
use relight::blend::{BlendSums, tiled::blend_into};
use relight::bundle::Bundle;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::env::MixedSky;
use relight::eval::synth::{bracketed_hdr, render_probe};
use relight::probe::{ProbeFrame, ProbeSampler};
use std::path::Path;
use std::time::Instant;

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let p = Pipeline::demo().expect("demo");
    let bundle = Bundle::open(&p.cache_path())
        .ok()
        .filter(|b| b.header().scene_hash == p.scene_hash())
        .expect("run `relight demo` or `cargo bench --bench table1` first to bake the demo bundle");
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).expect("probe");
    let sampler = ProbeSampler::new(&calib, &p.dome);
    let frames = 96;
    let weights: Vec<_> = (0..frames)
        .map(|f| {
            let sky = MixedSky::day(f as f64 / (frames - 1) as f64);
            let hdr = bracketed_hdr(&render_probe(&sky, &calib, 1), 1.5, 0.004, f as u64);
            sampler
                .sample(&ProbeFrame::Linear {
                    width: 512,
                    height: 512,
                    data: &hdr,
                })
                .expect("sample")
                .radiance
        })
        .collect();
    let all: Vec<u32> = (0..400).collect();
    // As a run does: the blend reads the planes blocked (`blend::blocked`).
    relight::blend::blocked::prepare(&bundle);
    let mut sums = BlendSums::default();
    let t0 = Instant::now();
    let mut full_bytes = 0;
    for r in &weights {
        full_bytes += blend_into(&bundle, r, &all, &mut sums);
    }
    let full_ms = t0.elapsed().as_secs_f64() * 1e3 / frames as f64;
    println!(
        "{:>26} {:>10} {:>10} {:>14} {:>8} {:>10}",
        "method", "ms/update", "MB/update", "cells/update", "full", "stale max"
    );
    println!(
        "{:>26} {full_ms:>10.2} {:>10.1} {:>14} {:>8} {:>10}",
        "full blend",
        full_bytes as f64 / frames as f64 / 1e6,
        400,
        frames,
        "0"
    );
    let energy = relight::prune::cell_energy(&bundle);
    for max_error in [1e-3, 5e-3, 1e-2] {
        let mut t = TemporalBlend::new(TemporalSettings {
            max_error,
            refresh_every: 256,
        });
        let mut stale_max: f64 = 0.0;
        let (mut bytes, mut cells, mut full) = (0u64, 0usize, 0usize);
        let t0 = Instant::now();
        for r in &weights {
            let u = t.update(&bundle, r, &all, &energy);
            stale_max = stale_max.max(t.stale_fraction(r, &all, &energy));
            bytes += u.bytes;
            cells += u.cells;
            full += usize::from(u.full);
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 / frames as f64;
        println!(
            "{:>26} {ms:>10.2} {:>10.1} {:>14.1} {full:>8} {:>9.2}%   ({:.1}x cheaper)",
            format!("temporal, max-error {max_error}"),
            bytes as f64 / frames as f64 / 1e6,
            cells as f64 / frames as f64,
            100.0 * stale_max,
            full_ms / ms
        );
    }
}
