//! The method at camera sizes from 640×480 to 3840×2160 (issue 12): bake time, bundle bytes, the
//! 400-cell blend against the machine's read bandwidth, the lighting-rate gain map, the per-frame
//! composite against a plain copy of the frame, and the live pipeline at 30 fps.
//!
//! `cargo bench --bench scale -- [--quick] [--sizes 640x480,1920x1080] [--run-seconds 10]
//! [--gpu] [--fine] [--json FILE]`. Bundles are cached in `out/bundles/` (baked on first use: about 3.5 min at
//! 1080p and 14 min at 4K on 2 cores). `--quick` measures 640×480 only. Every ratio compares
//! two things timed in the same run; medians throughout.
//!
//! - **Read bandwidth**: a parallel sum over a buffer of 2× the last-level cache (at least
//!   1 GiB), so that it streams from memory; the blend's bytes read over its time, as a fraction
//!   of it, taken pair by pair (a blend, then a read of the buffer, 11 times; the median of the
//!   fractions), since this shared machine's bandwidth drifts. The blend reads each kept non-zero
//!   plane once.
//! - **Update**: blend then gain map as the lighting stage runs them, and the gain map's share
//!   (its time over the blend's in the same update, median).
//! - **Composite**: [`Compositor::apply`] of a gain map (on rayon's pool, and serial as the
//!   pipeline's compositor thread runs it) against `copy_from_slice` of the same frame into a
//!   buffer of its size, and against the oracle [`Compositor::composite`]; the lookups alone per
//!   kernel (the power arithmetic and AVX2 gathers against one lookup at a time), in ns a
//!   channel. The composite runs on the camera's frame of the scene (rendered as the synthetic
//!   camera's keyframes are) and, serially, on uniformly random codes: the power arithmetic's
//!   worst case, with a toe lane in most groups of 16.
//! - **GPU** (`--gpu`): the same update (blend + gain map, read back) and per-frame composite
//!   (upload, composite, read back) on the adapter `backend = "gpu"` takes, named in the output
//!   (on a machine without a GPU that is lavapipe, the CPU Vulkan driver: a check, not a speed).
//! - **Fine cells** (`--fine`): the adaptive demo bundle at 640×480 (100 coarse cells split 8×8,
//!   6500 sources, 0.7 GB), its 400-frame cut and a blend of every source, against the same read
//!   bandwidth.
//! - **Live**: the synthetic 30 fps camera and 10 Hz probe (4 keyframes of the day, so that a 4K
//!   source starts in reasonable time), null sink, all stages on this machine's cores.

use rayon::prelude::*;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::bundle::PlaneSet;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::composite::{CompositePlan, Compositor, GainMap};
use relight::config::{Pipeline, TomlEdit};
use relight::demo::DEMO_PIPELINE;
use relight::env::MixedSky;
use relight::eval::synth::render_probe;
use relight::eval::synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe};
use relight::pipeline::{Limits, Method, NullSink, Policy, run};
use relight::probe::{ProbeFrame, ProbeSampler};
use relight::prune::cell_energy;
use relight::rng::hash4;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Serialize)]
struct Row {
    width: u32,
    height: u32,
    cells: usize,
    bake_s: f64,
    bundle_bytes: u64,
    influence_pixels: usize,
    object_pixels: usize,
    blend_ms: f64,
    /// Bytes of plane data one blend of every cell reads.
    blend_bytes: u64,
    blend_gb_s: f64,
    /// The blend's GB/s over the read bandwidth, median over pairs of a blend and a read of the
    /// buffer measured one after the other.
    blend_fraction_of_read_bandwidth: f64,
    /// The read bandwidth those pairs saw (the blend's GB/s over that median fraction).
    read_bandwidth_gb_s: f64,
    /// A parallel sum over the bundle's own mapped value sections, GB/s: what the mapping
    /// delivers (page-cache pages, 4 KiB each), against the anonymous buffer's bandwidth.
    bundle_read_gb_s: f64,
    blend_fraction_of_bundle_read: f64,
    gain_map_ms: f64,
    /// The gain map's time over the blend's, median over updates timed as the lighting stage
    /// runs them (blend, then gain map).
    gain_map_over_blend: f64,
    /// One update, blend and gain map, median.
    update_ms: f64,
    composite_ms: f64,
    /// The same on the calling thread alone, as the pipeline's compositor runs it.
    composite_serial_ms: f64,
    /// The serial composite of uniformly random camera codes (the power arithmetic's worst case).
    composite_random_serial_ms: f64,
    /// `composite_serial_ms / memcpy_ms`.
    serial_over_memcpy: f64,
    /// [`Compositor::apply_in_place`] on the frame, as the pipeline's compositor runs it.
    composite_in_place_ms: f64,
    /// `composite_in_place_ms / memcpy_ms`: the pipeline's per-frame cost against a copy.
    in_place_over_memcpy: f64,
    /// The fastest kernel's lookup of an active channel (all of them in one slice, the camera
    /// frame's codes), and the portable one's.
    lookup_ns: f64,
    lookup_portable_ns: f64,
    memcpy_ms: f64,
    composite_over_memcpy: f64,
    oracle_composite_ms: f64,
    fps_out: Option<f64>,
    latency_p99_ms: Option<f64>,
    dropped: Option<u64>,
    /// Lighting updates per second of the live run.
    lighting_hz: Option<f64>,
    gpu_update_ms: Option<f64>,
    gpu_composite_ms: Option<f64>,
}

#[derive(Debug, Serialize)]
struct FineRow {
    what: String,
    sources: usize,
    frames: usize,
    bundle_bytes: u64,
    blend_ms: f64,
    read_bytes: u64,
    blend_gb_s: f64,
    blend_fraction_of_read_bandwidth: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    machine: String,
    threads: usize,
    read_bandwidth_gb_s: f64,
    bandwidth_buffer_bytes: usize,
    gpu_adapter: Option<String>,
    rows: Vec<Row>,
    fine: Vec<FineRow>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median seconds of `reps` calls of `f`.
fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn last_level_cache_bytes() -> usize {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    (0..8)
        .filter_map(|i| read(&format!("/sys/devices/system/cpu/cpu0/cache/index{i}/size")))
        .filter_map(|s| {
            let s = s.trim();
            let (n, unit) = s.split_at(s.len() - 1);
            let n: usize = n.parse().ok()?;
            Some(match unit {
                "K" => n << 10,
                "M" => n << 20,
                _ => n,
            })
        })
        .max()
        .unwrap_or(64 << 20)
}

/// A buffer of 2× the last-level cache (at least 1 GiB) and a parallel read of it (summing u64
/// words): what this machine's memory delivers, measured beside each blend.
struct ReadBuffer(Vec<u64>);

impl ReadBuffer {
    fn new(bytes: usize) -> Self {
        Self((0..bytes / 8).map(|i| i as u64).collect())
    }

    fn bytes(&self) -> usize {
        8 * self.0.len()
    }

    /// GB/s of one read of the buffer.
    fn read_gb_s(&self) -> f64 {
        let t = Instant::now();
        let sum: u64 = self
            .0
            .par_chunks(1 << 16)
            .map(|c| c.iter().fold(0u64, |a, &b| a.wrapping_add(b)))
            .reduce(|| 0, u64::wrapping_add);
        std::hint::black_box(sum);
        self.bytes() as f64 / t.elapsed().as_secs_f64() / 1e9
    }

    /// GB/s, median of 5 reads after one.
    fn bandwidth(&self) -> f64 {
        self.read_gb_s();
        median((0..5).map(|_| self.read_gb_s()).collect())
    }
}

/// `f` timed in pairs with a read of `buffer`, one after the other, `reps` times after one call:
/// the bytes `f` says it read, the median seconds of `f`, and the median over pairs of
/// `bytes / seconds` over the read's GB/s (this shared machine's bandwidth drifts between runs,
/// so a fraction is taken pair by pair, not against a figure measured once).
fn paired(buffer: &ReadBuffer, reps: usize, mut f: impl FnMut() -> u64) -> (u64, f64, f64) {
    let first = f();
    let mut times = Vec::with_capacity(reps);
    let mut fractions = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        let bytes = f();
        let s = t.elapsed().as_secs_f64();
        let read = buffer.read_gb_s();
        times.push(s);
        fractions.push(bytes as f64 / s / 1e9 / read);
    }
    (first, median(times), median(fractions))
}

/// The light every row blends: the synthetic day at 0.3 (a sun and sky), through the probe.
fn day_light(sampler: &ProbeSampler, calib: &relight::calib::ProbeCalib) -> Vec<glam::Vec3> {
    let probe = render_probe(&MixedSky::day(0.3), calib, 1);
    sampler
        .sample(&ProbeFrame::Linear {
            width: calib.lens.width,
            height: calib.lens.height,
            data: &probe,
        })
        .expect("sample")
        .radiance
}

/// The camera's frame of the scene without the object under [`day_light`]'s sky, 8-bit sRGB, as
/// the synthetic camera renders its keyframes (white at 1.1× the 99th percentile of green).
fn camera_frame(p: &Pipeline) -> Vec<u8> {
    let sky = MixedSky::day(0.3);
    let size = p.camera.size();
    let q = relight::eval::truth::Quadrature::new(
        &sky,
        p.dome.spec().domain,
        relight::eval::synthetic::keyframe_quadrature(size),
    )
    .expect("quadrature");
    let img = relight::eval::truth::render_without_object(&p.camera, &p.scene, &q);
    let mut green: Vec<f32> = img.iter().map(|v| v[1]).collect();
    green.sort_by(f32::total_cmp);
    let white = 1.1 * green[(0.99 * (green.len() - 1) as f64) as usize].max(1e-6);
    let encoder = relight::composite::Srgb8Encoder::default();
    img.iter()
        .flatten()
        .map(|v| encoder.encode(v / white))
        .collect()
}

fn pipeline_of(w: u32, h: u32) -> Pipeline {
    // The demo camera scaled: the same field of view across, cropped to the aspect ratio.
    let s = f64::from(w) / 640.0;
    let text = TomlEdit::parse(DEMO_PIPELINE)
        .and_then(|t| t.set("camera.lens.width", i64::from(w)))
        .and_then(|t| t.set("camera.lens.height", i64::from(h)))
        .and_then(|t| t.set("camera.lens.fx", 540.0 * s))
        .and_then(|t| t.set("camera.lens.fy", 540.0 * s))
        .and_then(|t| t.set("camera.lens.cx", f64::from(w) / 2.0 + 1.5 * s))
        .and_then(|t| t.set("camera.lens.cy", f64::from(h) / 2.0 - 1.0 * s))
        .expect("demo lens")
        .text();
    Pipeline::from_str(&text, Path::new(&format!("pipelines/scale-{w}x{h}.toml")))
        .expect("pipeline")
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--list") {
        return;
    }
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let quick = args.iter().any(|a| a == "--quick");
    let sizes: Vec<(u32, u32)> = value("--sizes")
        .unwrap_or_else(|| {
            if quick {
                "640x480".into()
            } else {
                "640x480,1280x720,1920x1080,3840x2160".into()
            }
        })
        .split(',')
        .map(|s| {
            let (w, h) = s.split_once('x').expect("--sizes WxH,WxH");
            (w.parse().expect("width"), h.parse().expect("height"))
        })
        .collect();
    let run_seconds: f64 = value("--run-seconds")
        .map(|s| s.parse().expect("--run-seconds"))
        .unwrap_or(if quick { 5.0 } else { 10.0 });
    let json = PathBuf::from(value("--json").unwrap_or_else(|| "out/scale/scale.json".into()));
    let threads = rayon::current_num_threads();
    let llc = last_level_cache_bytes();
    let bw_bytes = (2 * llc).max(1 << 30);
    let buffer = ReadBuffer::new(bw_bytes);
    let bandwidth = buffer.bandwidth();
    let machine = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    eprintln!(
        "{machine}, {threads} threads: read bandwidth {bandwidth:.1} GB/s over {} MiB (last-level cache {} MiB)",
        bw_bytes >> 20,
        llc >> 20
    );
    let gpu = args.iter().any(|a| a == "--gpu").then(|| {
        relight::gpu::GpuContext::new(relight::gpu::Backend::Gpu)
            .expect("--gpu: an adapter")
            .expect("Backend::Gpu gives an adapter")
    });
    if let Some(g) = &gpu {
        eprintln!("GPU: {}", g.describe());
    }
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).expect("probe");
    let mut rows = Vec::new();
    println!(
        "| size | bake s | bundle MB | blend MB | blend ms | blend GB/s | of read bw | of bundle read | gain map ms | gain map / blend | update ms | composite ms (pool) | serial ms | in place ms | random codes ms | memcpy ms | serial / memcpy | in place / memcpy | oracle ms | fps_out | p99 ms | dropped | lighting Hz | GPU update ms | GPU composite ms |"
    );
    println!(
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for (w, h) in sizes {
        let p = pipeline_of(w, h);
        let path = p.cache_path();
        let t0 = Instant::now();
        let (bundle, how) = relight::cache::cached(&p, &path, &|_| {}).expect("bundle");
        let bake_s = match how {
            relight::cache::Cached::Baked { seconds, .. } => seconds,
            relight::cache::Cached::Hit => relight::bundle::describe(&bundle)["bake_seconds"]
                .as_f64()
                .unwrap_or(f64::NAN),
        };
        eprintln!(
            "{w}x{h}: bundle {} ({:.0} s)",
            path.display(),
            t0.elapsed().as_secs_f64()
        );
        // As a run does: the blend reads the planes blocked (`blend::blocked`).
        relight::blend::blocked::prepare(&bundle);
        let sampler = ProbeSampler::new(&calib, bundle.dome());
        let weights = day_light(&sampler, &calib);
        let all: Vec<u32> = (0..bundle.sources() as u32).collect();
        let mut sums = BlendSums::default();
        let (read, blend_s, blend_fraction) = paired(&buffer, 11, || {
            blend_into(&bundle, &weights, &all, &mut sums)
        });
        let blend_gb_s = read as f64 / blend_s / 1e9;
        let mapped: u64 = [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow]
            .iter()
            .map(|&set| bundle.values(set).len() as u64)
            .sum();
        let map_s = time(5, || {
            let mut sum = 0u64;
            for set in [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow] {
                let (_, words, _) = bytemuck::pod_align_to::<u8, u64>(bundle.values(set));
                sum = sum.wrapping_add(
                    words
                        .par_chunks(1 << 16)
                        .map(|c| c.iter().fold(0u64, |a, &b| a.wrapping_add(b)))
                        .reduce(|| 0, u64::wrapping_add),
                );
            }
            std::hint::black_box(sum);
        });
        let bundle_read_gb_s = mapped as f64 / map_s / 1e9;
        let compositor = Compositor::default();
        let plan = CompositePlan::new(&bundle);
        let mut map = GainMap::default();
        let gain_s = time(7, || {
            compositor
                .gain_map(&plan, &bundle, &sums, &mut map)
                .expect("gain map")
        });
        // The update as the lighting stage runs it, blend then gain map, timed as one and
        // against the blend alone in the same pairs.
        let mut update_over_blend = Vec::new();
        let mut update_times = Vec::new();
        for _ in 0..11 {
            let t = Instant::now();
            blend_into(&bundle, &weights, &all, &mut sums);
            let b = t.elapsed().as_secs_f64();
            compositor
                .gain_map(&plan, &bundle, &sums, &mut map)
                .expect("gain map");
            let u = t.elapsed().as_secs_f64();
            update_times.push(u);
            update_over_blend.push((u - b) / b);
        }
        let update_s = median(update_times);
        let gain_over_blend = median(update_over_blend);
        let index_s = time(7, || map.index_runs(&plan));
        eprintln!(
            "{w}x{h}: indexing the active runs {:.2} ms of the gain map",
            1e3 * index_s
        );
        eprintln!(
            "{w}x{h}: {} of {} influence pixels active ({:.1} %), {} runs",
            map.active_influence_pixels(),
            bundle.region().influence.len(),
            100.0 * map.active_influence_pixels() as f64 / bundle.region().influence.len() as f64,
            map.active_runs(),
        );
        // The camera frame of the scene (what the compositor meets), and uniformly random codes
        // (the worst case for the power arithmetic: a toe lane in most groups of 16).
        let camera = camera_frame(&p);
        let random: Vec<u8> = (0..3 * w as u64 * u64::from(h))
            .map(|i| (hash4(4, i, 0, 0) % 256) as u8)
            .collect();
        let mut out = vec![0u8; camera.len()];
        let mut out_vec = Vec::with_capacity(camera.len());
        let apply_s = time(31, || {
            compositor
                .apply(&plan, &map, &camera, w, h, &mut out_vec)
                .expect("apply")
        });
        let serial_s = time(31, || {
            compositor
                .apply_serial(&plan, &map, &camera, w, h, &mut out_vec)
                .expect("apply")
        });
        // In place, as the pipeline's compositor runs it: a fresh copy of the frame before each
        // (untimed; it leaves the frame in cache as a source that just wrote it does).
        let mut frame = camera.clone();
        let mut in_place = Vec::with_capacity(31);
        for _ in 0..32 {
            frame.copy_from_slice(&camera);
            let t = Instant::now();
            compositor
                .apply_in_place(&plan, &map, &mut frame, w, h)
                .expect("apply in place");
            in_place.push(t.elapsed().as_secs_f64());
        }
        in_place.remove(0);
        let in_place_s = median(in_place);
        let random_s = time(31, || {
            compositor
                .apply_serial(&plan, &map, &random, w, h, &mut out_vec)
                .expect("apply")
        });
        // The lookups alone, every active channel of the map in one slice, per kernel.
        let active: Vec<u16> = map
            .gains
            .iter()
            .copied()
            .filter(|&l| l != relight::composite::GAIN_ONE)
            .collect();
        // The camera frame's codes at the active channels, in the map's order.
        let mut codes = Vec::with_capacity(active.len());
        for (p, &slot) in plan.pixel_slots().iter().enumerate() {
            if slot == relight::composite::SLOT_NONE || slot & relight::composite::SLOT_OBJECT != 0
            {
                continue;
            }
            for c in 0..3 {
                if map.gains[3 * slot as usize + c] != relight::composite::GAIN_ONE {
                    codes.push(camera[3 * p + c]);
                }
            }
        }
        let mut looked_up = vec![0u8; codes.len()];
        let table = relight::composite::ApplyTable::get();
        let scales: Vec<u16> = active.iter().map(|&l| table.scale(l)).collect();
        let mut lookup_ns = Vec::new();
        for k in relight::composite::LookupKernel::available() {
            let s = time(31, || {
                table.apply_with(k, &codes, &mut looked_up, &active, &scales)
            });
            lookup_ns.push(1e9 * s / active.len().max(1) as f64);
            eprintln!(
                "{w}x{h}: lookups {}: {} channels {:.3} ms, {:.2} ns a channel",
                k.name(),
                active.len(),
                1e3 * s,
                1e9 * s / active.len().max(1) as f64
            );
        }
        let memcpy_s = time(31, || {
            out.copy_from_slice(&camera);
            std::hint::black_box(&mut out);
        });
        eprintln!(
            "{w}x{h}: composite {:.3} ms on the pool, {:.3} ms serial, {:.3} ms in place ({:.3} ms serial on random codes); memcpy {:.3} ms",
            1e3 * apply_s,
            1e3 * serial_s,
            1e3 * in_place_s,
            1e3 * random_s,
            1e3 * memcpy_s
        );
        let oracle_s = time(5, || {
            compositor
                .composite(&bundle, &sums, &camera, w, h, &mut out_vec)
                .expect("composite")
        });
        let (mut gpu_update_ms, mut gpu_composite_ms) = (None, None);
        if let Some(ctx) = &gpu {
            let l = relight::gpu::GpuLighting::new(ctx, &bundle, &plan).expect("upload");
            let mut gmap = GainMap::default();
            gpu_update_ms = Some(
                1e3 * time(5, || {
                    l.update(&weights, &all, None, None, &plan, &mut gmap)
                        .expect("gpu update")
                }),
            );
            let mut frames = relight::gpu::GpuFrames::new(ctx, &plan);
            gpu_composite_ms = Some(
                1e3 * time(11, || {
                    frames
                        .apply(&gmap, 1, &camera, &mut out_vec)
                        .expect("gpu apply")
                }),
            );
        }
        let live = (run_seconds > 0.0).then(|| {
            let energy = cell_energy(&bundle);
            let day = Arc::new(
                SyntheticDay::new(&p.camera, &p.scene, p.dome.spec().domain, &calib, 4, 20.0)
                    .expect("day"),
            );
            let method = Method::plain(&bundle, &sampler, &energy, &plan);
            run(
                &method,
                Box::new(SyntheticCamera::new(day.clone(), 30.0).expect("camera")),
                Box::new(SyntheticProbe::new(day, 10.0).expect("probe")),
                Box::new(NullSink),
                Policy::Live,
                Limits {
                    duration: Some(Duration::from_secs_f64(run_seconds)),
                    ..Default::default()
                },
                2,
            )
            .expect("run")
        });
        if let Some(r) = &live {
            eprintln!(
                "{w}x{h}: live {} in, {} out, dropped: camera source {}, compositor {}, sink {}; \
                 {} lighting updates (p50 {:.1} ms), latency p99 {:.1} ms",
                r.frames_in,
                r.frames_out,
                r.dropped.camera_source,
                r.dropped.compositor,
                r.dropped.sink,
                r.lighting_updates,
                r.lighting_ms.p50,
                r.latency_ms.p99
            );
        }
        let row = Row {
            width: w,
            height: h,
            cells: bundle.sources(),
            bake_s,
            bundle_bytes: bundle.bytes(),
            influence_pixels: bundle.region().influence.len(),
            object_pixels: bundle.region().object.len(),
            blend_ms: 1e3 * blend_s,
            blend_gb_s,
            blend_bytes: read,
            blend_fraction_of_read_bandwidth: blend_fraction,
            read_bandwidth_gb_s: read as f64 / blend_s / 1e9 / blend_fraction,
            bundle_read_gb_s,
            blend_fraction_of_bundle_read: blend_gb_s / bundle_read_gb_s,
            gain_map_ms: 1e3 * gain_s,
            gain_map_over_blend: gain_over_blend,
            update_ms: 1e3 * update_s,
            composite_ms: 1e3 * apply_s,
            composite_serial_ms: 1e3 * serial_s,
            composite_random_serial_ms: 1e3 * random_s,
            serial_over_memcpy: serial_s / memcpy_s,
            composite_in_place_ms: 1e3 * in_place_s,
            in_place_over_memcpy: in_place_s / memcpy_s,
            lookup_ns: lookup_ns.last().copied().unwrap_or(f64::NAN),
            lookup_portable_ns: lookup_ns[0],
            memcpy_ms: 1e3 * memcpy_s,
            composite_over_memcpy: apply_s / memcpy_s,
            oracle_composite_ms: 1e3 * oracle_s,
            fps_out: live.as_ref().map(|r| r.fps_out),
            latency_p99_ms: live.as_ref().map(|r| r.latency_ms.p99),
            dropped: live
                .as_ref()
                .map(|r| r.dropped.camera_source + r.dropped.compositor + r.dropped.sink),
            lighting_hz: live
                .as_ref()
                .map(|r| r.lighting_updates as f64 / run_seconds),
            gpu_update_ms,
            gpu_composite_ms,
        };
        let opt = |v: Option<f64>, d: usize| v.map_or("—".into(), |v| format!("{v:.d$}"));
        println!(
            "| {w}×{h} | {:.0} | {:.0} | {:.1} | {:.2} | {:.1} | {:.0} % | {:.0} % | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1}× | {:.1}× | {:.2} | {} | {} | {} | {} | {} | {} |",
            row.bake_s,
            row.bundle_bytes as f64 / 1e6,
            row.blend_bytes as f64 / 1e6,
            row.blend_ms,
            row.blend_gb_s,
            100.0 * row.blend_fraction_of_read_bandwidth,
            100.0 * row.blend_fraction_of_bundle_read,
            row.gain_map_ms,
            row.gain_map_over_blend,
            row.update_ms,
            row.composite_ms,
            row.composite_serial_ms,
            row.composite_in_place_ms,
            row.composite_random_serial_ms,
            row.memcpy_ms,
            row.serial_over_memcpy,
            row.in_place_over_memcpy,
            row.oracle_composite_ms,
            opt(row.fps_out, 2),
            opt(row.latency_p99_ms, 1),
            row.dropped.map_or("—".into(), |d| d.to_string()),
            opt(row.lighting_hz, 1),
            opt(row.gpu_update_ms, 1),
            opt(row.gpu_composite_ms, 2),
        );
        rows.push(row);
    }
    let mut fine = Vec::new();
    if args.iter().any(|a| a == "--fine") {
        let p = Pipeline::demo_adaptive().expect("adaptive demo");
        let (bundle, _) =
            relight::cache::cached(&p, &p.cache_path(), &|_| {}).expect("adaptive bundle");
        let sampler = ProbeSampler::new(&calib, relight::light::sampling_dome(&bundle));
        let radiance = day_light(&sampler, &calib);
        let energy = cell_energy(&bundle);
        let variation = relight::cut::fine_variation(&bundle);
        let cut = relight::light::check_cut(&bundle, p.file.run.cut).expect("cut");
        let choice = relight::light::choose(
            &bundle,
            &energy,
            &variation,
            p.file.run.pruning,
            cut,
            &radiance,
        );
        let every: Vec<u32> = (0..bundle.sources() as u32).collect();
        println!();
        println!(
            "| 640×480, 100 coarse + 6400 fine cells | frames | blend ms | MB read | GB/s | of read bw |"
        );
        println!("|---|---|---|---|---|---|");
        for (what, kept, frames) in [
            ("the cut", &choice.report.kept, choice.frames),
            ("every source", &every, every.len()),
        ] {
            let mut sums = BlendSums::default();
            let (read, t, fraction) = paired(&buffer, 7, || {
                blend_into(&bundle, &choice.weights, kept, &mut sums)
            });
            let gb_s = read as f64 / t / 1e9;
            println!(
                "| {what} | {frames} | {:.2} | {:.0} | {gb_s:.1} | {:.0} % |",
                1e3 * t,
                read as f64 / 1e6,
                100.0 * fraction
            );
            fine.push(FineRow {
                what: what.into(),
                sources: bundle.sources(),
                frames,
                bundle_bytes: bundle.bytes(),
                blend_ms: 1e3 * t,
                read_bytes: read,
                blend_gb_s: gb_s,
                blend_fraction_of_read_bandwidth: fraction,
            });
        }
    }
    let report = Report {
        machine,
        threads,
        read_bandwidth_gb_s: bandwidth,
        bandwidth_buffer_bytes: bw_bytes,
        gpu_adapter: gpu.as_ref().map(|g| g.describe()),
        rows,
        fine,
    };
    if let Some(dir) = json.parent() {
        std::fs::create_dir_all(dir).expect("json directory");
    }
    std::fs::write(&json, serde_json::to_string_pretty(&report).expect("json"))
        .expect("write json");
    eprintln!("wrote {}", json.display());
}
