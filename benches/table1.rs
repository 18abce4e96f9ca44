//! The paper's Table 1 on the demo scene, and the blend's read bandwidth against this machine's.
//!
//! `cargo bench --bench table1` — prints two tables. Uses the cached demo bundle in `out/bundles/`
//! (as `relight demo` leaves it), else bakes it first (≈ 35 s).
//!
//! Table 1: cells kept {6, 25, 90, 190, 400} (the largest contributions under a sunny sky, as the
//! paper's threshold keeps the brightest) → median blend time over 21 runs and the relative RMSE of
//! `I_o` over the region against the unpruned blend — dropping the rest, and with ambient fill —
//! with the paper's times (6-CPU SGI Onyx2, dense 400 full frames) beside ours.
//!
//! Bandwidth: bytes of plane data the blend reads per second, against a plain parallel sum over a
//! 1 GiB buffer measured in the same run (the machine's read bandwidth).

use glam::Vec3;
use rayon::prelude::*;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::bundle::Bundle;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::env::ProceduralSky;
use relight::eval::synth::render_probe;
use relight::probe::{ProbeFrame, ProbeSampler};
use relight::prune::{Pruning, cell_energy};
use std::path::Path;
use std::time::Instant;

const RUNS: usize = 21;
const PAPER: [(usize, f64); 5] = [(6, 0.08), (25, 0.2), (90, 0.33), (190, 0.55), (400, 1.2)];

fn median_ms(mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..RUNS)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[RUNS / 2]
}

fn demo_bundle(p: &Pipeline) -> Bundle {
    eprintln!(
        "demo bundle: {} (baked if missing)",
        p.cache_path().display()
    );
    relight::cache::cached(p, &p.cache_path(), &|_| {})
        .expect("demo bundle")
        .0
}

/// `I_o` over the region, luminance-free: all three sums per pixel, object then influence (S − D).
fn image(s: &BlendSums) -> Vec<f32> {
    let mut v: Vec<f32> = s.object.iter().flatten().copied().collect();
    for (a, b) in s.unshadowed.iter().zip(&s.shadow) {
        v.extend((0..3).map(|c| a[c] - b[c]));
    }
    v
}

fn rel_rmse(a: &[f32], b: &[f32]) -> f64 {
    let (mut n, mut d) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        n += f64::from(x - y).powi(2);
        d += f64::from(*y).powi(2);
    }
    (n / d).sqrt()
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let p = Pipeline::demo().expect("demo pipeline");
    let b = demo_bundle(&p);
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).expect("probe");
    let env = ProceduralSky::parse("sunny").expect("sky");
    let frame = render_probe(&env, &calib, 2);
    let w = ProbeSampler::new(&calib, &p.dome)
        .sample(&ProbeFrame::Linear {
            width: 512,
            height: 512,
            data: &frame,
        })
        .expect("sample");
    let r: Vec<Vec3> = w.radiance;
    let energy = cell_energy(&b);
    let mut sums = BlendSums::default();
    let all: Vec<u32> = (0..r.len() as u32).collect();
    // As a run does: the blend reads the planes blocked (`blend::blocked`).
    relight::blend::blocked::prepare(&b);
    blend_into(&b, &r, &all, &mut sums);
    let reference = image(&sums);

    println!(
        "Table 1 on the demo scene ({}x{}, {} region pixels, {} threads)",
        b.header().width,
        b.header().height,
        b.region().object.len() + b.region().influence.len(),
        rayon::current_num_threads()
    );
    let fill = relight::blend::ambient::AmbientFill::new(&b);
    let mut filled = BlendSums::default();
    println!(
        "{:>6} {:>12} {:>12} {:>14} {:>16} {:>16}",
        "cells", "blend ms", "MB read", "rel RMSE I_o", "+ ambient fill", "paper s (Onyx2)"
    );
    let mut rows = Vec::new();
    for (k, paper) in PAPER {
        let kept = Pruning::Count { k }.apply(&r, &energy).kept;
        let mut bytes = 0;
        let ms = median_ms(|| bytes = blend_into(&b, &r, &kept, &mut sums));
        let err = rel_rmse(&image(&sums), &reference);
        fill.blend(&b, &r, &energy, &kept, &mut filled);
        let err_fill = rel_rmse(&image(&filled), &reference);
        println!(
            "{k:>6} {ms:>12.2} {:>12.1} {err:>14.2e} {err_fill:>16.2e} {paper:>16.2}",
            bytes as f64 / 1e6
        );
        rows.push((k, ms, bytes));
    }

    // The machine's read bandwidth: a parallel sum over 1 GiB, median of a few runs.
    let buf: Vec<f32> = (0..(1usize << 28)).map(|i| (i & 1023) as f32).collect();
    let mut sink = 0.0f32;
    let mem_ms = median_ms(|| {
        // Eight independent accumulators so the sum vectorizes and only memory limits it.
        sink += buf
            .par_chunks(1 << 16)
            .map(|c| {
                let mut acc = [0.0f32; 8];
                for v in c.chunks_exact(8) {
                    for k in 0..8 {
                        acc[k] += v[k];
                    }
                }
                acc.iter().sum::<f32>()
            })
            .sum::<f32>();
    });
    let mem_gbs = (buf.len() * 4) as f64 / (mem_ms * 1e-3) / 1e9;
    println!();
    println!("read bandwidth (parallel sum over 1 GiB): {mem_gbs:.1} GB/s   [{sink:.0}]");
    println!(
        "{:>6} {:>14} {:>22}",
        "cells", "blend GB/s", "fraction of bandwidth"
    );
    for (k, ms, bytes) in rows {
        let gbs = bytes as f64 / (ms * 1e-3) / 1e9;
        println!("{k:>6} {gbs:>14.1} {:>21.0}%", 100.0 * gbs / mem_gbs);
    }
}
