//! Bake throughput on a reduced demo scene (160×120), pixels per second, at 1, 2 and 4 strata.
//!
//! `cargo bench --bench bake`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use relight::bake::bake;
use relight::config::Pipeline;
use std::path::Path;

fn small_demo(strata: u32) -> Pipeline {
    let text = relight::demo::small_demo()
        .set("bake.strata", strata)
        .expect("the demo has [bake] strata")
        .text();
    Pipeline::from_str(&text, Path::new("pipelines/demo.toml")).expect("demo pipeline")
}

fn bench_bake(c: &mut Criterion) {
    let mut group = c.benchmark_group("bake_160x120");
    group.sample_size(10);
    group.throughput(Throughput::Elements(160 * 120));
    for strata in [1u32, 2, 4] {
        let p = small_demo(strata);
        group.bench_function(format!("strata_{strata}"), |b| {
            b.iter(|| bake(&p.camera, &p.scene, &p.dome, &p.file.bake, &|_| {}).expect("bake"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_bake);
criterion_main!(benches);
