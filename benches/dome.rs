//! `cell_of` throughput: the ring lookup against a naive nearest-centre scan over all cells.
//!
//! `cargo bench --bench dome`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use relight::dome::{Domain, Dome, DomeSpec};
use relight::rng::{hash4, unit_pair};
use std::hint::black_box;

fn directions(n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let (u, v) = unit_pair(hash4(7, i as u64, 0, 0));
            let z = u;
            let s = (1.0 - z * z).sqrt();
            let phi = std::f64::consts::TAU * v;
            Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32)
        })
        .collect()
}

fn naive_cell_of(centres: &[Vec3], d: Vec3) -> u32 {
    let mut best = (f32::NEG_INFINITY, 0u32);
    for (i, c) in centres.iter().enumerate() {
        let dot = c.dot(d);
        if dot > best.0 {
            best = (dot, i as u32);
        }
    }
    best.1
}

fn bench_cell_of(c: &mut Criterion) {
    let dirs = directions(4096);
    let mut group = c.benchmark_group("cell_of");
    group.throughput(Throughput::Elements(dirs.len() as u64));
    for cells in [400u32, 6400] {
        let dome = Dome::new(DomeSpec {
            cells,
            domain: Domain::UpperHemisphere,
        })
        .expect("valid dome");
        let centres: Vec<Vec3> = dome.cells().iter().map(|c| c.centre).collect();
        group.bench_function(format!("rings/{cells}"), |b| {
            b.iter(|| {
                dirs.iter()
                    .map(|d| dome.cell_of(black_box(*d)).unwrap_or(0))
                    .fold(0u32, u32::wrapping_add)
            })
        });
        if cells <= 400 {
            group.bench_function(format!("naive_scan/{cells}"), |b| {
                b.iter(|| {
                    dirs.iter()
                        .map(|d| naive_cell_of(&centres, black_box(*d)))
                        .fold(0u32, u32::wrapping_add)
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_cell_of);
criterion_main!(benches);
