//! The GPU path against the CPU path, on whatever adapter `Backend::Gpu` finds: in CI Mesa's
//! lavapipe (a CPU Vulkan driver; `.ci/run` installs it). Without any adapter these tests fail
//! with the install hint: the GPU path is part of the product, not an optional extra.

mod common;

use glam::Vec3;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::composite::{CompositePlan, Compositor, GainMap};
use relight::gpu::{Backend, GpuContext, GpuFrames, GpuLighting};
use relight::rng::{hash4, unit_pair};

fn context() -> GpuContext {
    GpuContext::new(Backend::Gpu)
        .unwrap_or_else(|e| panic!("{e}"))
        .expect("Backend::Gpu gives an adapter or an error")
}

/// A sky with a sun and coloured sky light, all finite (the GPU path's domain).
fn sky(n: usize, seed: u64) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let (a, c) = unit_pair(hash4(8, i as u64, seed, 0));
            let v = Vec3::new(a as f32, c as f32, 0.5) * 0.1;
            if i == 57 { v + Vec3::splat(50.0) } else { v }
        })
        .collect()
}

/// The GPU's per-frame composite of `map` (update `version`) on `cam`, and the CPU oracle's
/// `Compositor::composite` of the same blend: within one code value everywhere (the gain map's
/// bound, `tests/composite.rs`). Returns both frames.
fn gpu_within_one_code(
    frames: &mut GpuFrames,
    map: &GainMap,
    version: u64,
    cam: &[u8],
    (b, cpu): (&relight::bundle::Bundle, &relight::blend::BlendSums),
) -> (Vec<u8>, Vec<u8>) {
    let (w, h) = (b.header().width, b.header().height);
    let (mut got, mut want) = (Vec::new(), Vec::new());
    frames.apply(map, version, cam, &mut got).unwrap();
    Compositor::default()
        .composite(b, cpu, cam, w, h, &mut want)
        .unwrap();
    let worst = got.iter().zip(&want).map(|(a, b)| a.abs_diff(*b)).max();
    assert!(
        worst <= Some(1),
        "update {version}: {worst:?} codes from the CPU oracle"
    );
    (got, want)
}

#[test]
fn gpu_blend_gain_map_and_composite_equal_the_cpu_oracle() {
    let ctx = context();
    eprintln!("adapter: {}", ctx.describe());
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let b = common::baked(&p, dir.path(), "g.bundle");
    let (w, h) = (b.header().width, b.header().height);
    let n = b.sources();
    let plan = CompositePlan::new(&b);
    // The whole bundle in one binding, and split into bindings of 4 MiB (a 64x32 tile holds up to 1.6 MB) (many chunks per set).
    let whole = GpuLighting::new(&ctx, &b, &plan).unwrap();
    let split = GpuLighting::with_binding_limit(&ctx, &b, &plan, 4 << 20).unwrap();
    assert_eq!(whole.chunks, 3, "one chunk per set in one binding");
    assert!(split.chunks > 3, "{} chunks", split.chunks);
    let compositor = Compositor::default();
    let mut frames = GpuFrames::new(&ctx, &plan);
    let (mut worst_sum, mut off, mut total) = (0.0f32, 0usize, 0usize);
    for (seed, kept) in [
        (1u64, (0..n as u32).collect::<Vec<_>>()),
        (2, (0..n as u32).filter(|i| i % 3 != 1).collect()),
        (3, vec![57, 3, 200]),
    ] {
        let r = sky(n, seed);
        let mut cpu = BlendSums::default();
        blend_into(&b, &r, &kept, &mut cpu);
        for gpu_l in [&whole, &split] {
            let mut gpu = BlendSums::default();
            gpu_l.blend_sums(&r, &kept, None, &mut gpu).unwrap();
            for (a, c) in [
                (&gpu.object, &cpu.object),
                (&gpu.unshadowed, &cpu.unshadowed),
                (&gpu.shadow, &cpu.shadow),
            ] {
                assert_eq!(a.len(), c.len());
                let scale = c.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
                for (x, y) in a.iter().flatten().zip(c.iter().flatten()) {
                    worst_sum = worst_sum.max((x - y).abs() / scale.max(1e-30));
                }
            }
        }
        // The gain map on the GPU, composited on the GPU, against the CPU oracle.
        let mut map = GainMap::default();
        split
            .update(&r, &kept, None, None, &plan, &mut map)
            .unwrap();
        let cam: Vec<u8> = (0..3 * w * h)
            .map(|i| (hash4(4, u64::from(i), seed, 0) % 256) as u8)
            .collect();
        let (mut got, want) = gpu_within_one_code(&mut frames, &map, seed, &cam, (&b, &cpu));
        off += got.iter().zip(&want).filter(|(a, b)| a != b).count();
        total += got.len();
        // The GPU's per-frame composite of the CPU's gain map is the CPU's, byte for byte.
        let mut cpu_map = GainMap::default();
        compositor.gain_map(&plan, &b, &cpu, &mut cpu_map).unwrap();
        let mut cpu_out = Vec::new();
        compositor
            .apply(&plan, &cpu_map, &cam, w, h, &mut cpu_out)
            .unwrap();
        frames.apply(&cpu_map, 1000 + seed, &cam, &mut got).unwrap();
        assert!(
            got == cpu_out,
            "seed {seed}: GPU apply differs from the CPU apply"
        );
        // The same map again (not re-uploaded) on another frame.
        let cam2: Vec<u8> = cam.iter().map(|v| v.wrapping_add(77)).collect();
        compositor
            .apply(&plan, &cpu_map, &cam2, w, h, &mut cpu_out)
            .unwrap();
        frames
            .apply(&cpu_map, 1000 + seed, &cam2, &mut got)
            .unwrap();
        assert!(got == cpu_out, "seed {seed}: a reused map differs");
    }
    eprintln!(
        "gpu: blend within {worst_sum:.2e} of the CPU's (relative to the largest sum); \
         composite {off} of {total} bytes one code from the oracle"
    );
    // f32 sums of the same terms in the same order; the GPU may fuse multiply-adds: measured
    // ~1e-7 on lavapipe, bound 1e-5.
    assert!(worst_sum < 1e-5, "{worst_sum}");
    // Off by one where the level's 0.26 % (and a GPU division's ulps) straddle a threshold:
    // measured 2.4 % of all bytes on these frames, bound 2x that.
    assert!((off as f64) < 0.05 * total as f64);
    // Inputs of the wrong size are errors, not panics.
    let mut out = Vec::new();
    assert!(
        frames
            .apply(&GainMap::default(), 9, &[0; 3], &mut out)
            .is_err()
    );
    assert!(
        whole
            .blend_sums(&[Vec3::ONE; 3], &[0], None, &mut BlendSums::default())
            .is_err()
    );
}

/// `Backend::Cpu` opens nothing; `Backend::Auto` never takes a CPU (software) adapter.
#[test]
fn auto_never_picks_a_software_adapter() {
    assert!(GpuContext::new(Backend::Cpu).unwrap().is_none());
    if let Some(ctx) = GpuContext::new(Backend::Auto).unwrap() {
        assert_ne!(
            ctx.info.device_type,
            wgpu::DeviceType::Cpu,
            "{}",
            ctx.describe()
        );
    }
}

/// The pipeline with the GPU backend: a lossless replay gives every frame within one code of the
/// CPU backend's (the same probe frames applied in the same order); `relight run --backend gpu`
/// runs live and names its adapter.
#[test]
fn the_pipeline_on_the_gpu_backend() {
    use common::stream::{KeepAll, method, record, setup};
    use relight::pipeline::{Limits, Pace, Policy, ReplayCamera, ReplayProbe, run};
    let ctx = context();
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 12);
    let lighting = GpuLighting::new(&ctx, &s.bundle, &s.plan).unwrap();
    let replay = |m: &relight::pipeline::Method<'_>| {
        let got = KeepAll::default();
        let r = run(
            m,
            Box::new(ReplayCamera::open(dir.path(), Pace::Fast, false).unwrap()),
            Box::new(ReplayProbe::open(dir.path(), Pace::Fast, false).unwrap()),
            Box::new(got.clone()),
            Policy::Lossless,
            Limits::default(),
            2,
        )
        .unwrap();
        assert_eq!(r.frames_out, 12);
        (got.frames(), r.backend)
    };
    let (cpu, cpu_backend) = replay(&method(&s));
    let (gpu, gpu_backend) = replay(&relight::pipeline::Method {
        blend: relight::pipeline::Blend::Gpu(&lighting),
        light: relight::pipeline::LightInput::Probe,
        light_filter: relight::probe::filter::LightFilterSpec::OFF,
        overlay: false,
        ..method(&s)
    });
    // The report says where it ran.
    assert_eq!(cpu_backend, "cpu");
    assert!(gpu_backend.starts_with("gpu: ") && gpu_backend.contains(&ctx.info.name));
    for (k, (a, b)) in gpu.iter().zip(&cpu).enumerate() {
        let worst = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max();
        assert!(
            worst <= Some(1),
            "frame {k}: {worst:?} codes from the CPU backend"
        );
    }
    // From the command line, on the small demo with its synthetic camera (lossless, so that every
    // frame is composited whatever the speed of a software adapter on a loaded machine).
    let run_dir = tempfile::tempdir().unwrap();
    common::write(run_dir.path(), "small.toml", &common::small_demo_text());
    let out = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .current_dir(run_dir.path())
        .args([
            "run",
            "small.toml",
            "--frames",
            "30",
            "--backend",
            "gpu",
            "--policy",
            "lossless",
        ])
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(stderr.contains("backend: GPU"), "{stderr}");
    assert!(stderr.contains("30 out"), "{stderr}");
}

/// `[run] backend` is read, and a GPU backend with a CPU-only light model is refused by name.
#[test]
fn backend_settings_are_checked() {
    use relight::config::Pipeline;
    let parse = |f: common::Fixture| Pipeline::from_str(&f.text(), std::path::Path::new("b.toml"));
    let p = parse(common::Fixture::small_demo().add("run.backend", "auto")).unwrap();
    assert_eq!(p.file.run.backend, Backend::Auto);
    let e = parse(
        common::Fixture::small_demo()
            .add("run.backend", "gpu")
            .add_toml("run.temporal", "{ max-error = 0.005, refresh-every = 256 }"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("b.toml") && e.contains("cpu-only"), "{e}");
    let e = parse(common::Fixture::small_demo().add("run.backend", "cuda"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cuda"), "{e}");
}

/// RGB transport (`[bake] bounces`): the GPU blends a source's three planes per channel as the CPU
/// does, and its gain map carries ratios above 1 (the floor lit by the object) as the CPU's.
#[test]
fn gpu_blends_rgb_transport_as_the_cpu() {
    let ctx = context();
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo()
        .add("bake.bounces", 1)
        .add("bake.bounce_samples", 8)
        .text();
    let p = relight::config::Pipeline::from_str(&text, std::path::Path::new("rgb.toml")).unwrap();
    let b = common::baked(&p, dir.path(), "rgb.bundle");
    assert_eq!(b.channels(), 3);
    let (w, h) = (b.header().width, b.header().height);
    let n = b.sources();
    let plan = CompositePlan::new(&b);
    let gpu_l = GpuLighting::new(&ctx, &b, &plan).unwrap();
    let mut frames = GpuFrames::new(&ctx, &plan);
    for (seed, kept) in [
        (1u64, (0..n as u32).collect::<Vec<_>>()),
        (2, vec![57, 3, 200]),
    ] {
        let r = sky(n, seed);
        let (mut cpu, mut gpu) = (BlendSums::default(), BlendSums::default());
        blend_into(&b, &r, &kept, &mut cpu);
        gpu_l.blend_sums(&r, &kept, None, &mut gpu).unwrap();
        // As for scalar transport: the same f32 sums, fused or not.
        assert_sums_within(&gpu, &cpu, "rgb");
        let mut map = GainMap::default();
        gpu_l
            .update(&r, &kept, None, None, &plan, &mut map)
            .unwrap();
        let cam: Vec<u8> = (0..3 * w * h)
            .map(|i| (hash4(5, u64::from(i), seed, 0) % 200) as u8)
            .collect();
        let (got, _) = gpu_within_one_code(&mut frames, &map, seed, &cam, (&b, &cpu));
        if seed == 1 {
            let raised = got.iter().zip(&cam).filter(|(g, c)| g > c).count();
            eprintln!("rgb: {raised} bytes raised above the camera's");
        }
    }
}

/// Every value of the GPU's sums within 1e-5 of the largest unshadowed sum of the CPU's: the same
/// f32 sums, fused or in another order (measured 2.1e-7 for scalar transport, a fiftieth).
fn assert_sums_within(gpu: &BlendSums, cpu: &BlendSums, what: &str) {
    let scale = cpu
        .unshadowed
        .iter()
        .flatten()
        .fold(0.0f32, |m, v| m.max(v.abs()));
    for (x, y) in [
        (&gpu.object, &cpu.object),
        (&gpu.unshadowed, &cpu.unshadowed),
        (&gpu.shadow, &cpu.shadow),
    ]
    .into_iter()
    .flat_map(|(a, c)| a.iter().flatten().zip(c.iter().flatten()))
    {
        assert!((x - y).abs() <= 1e-5 * scale, "{what}: {x} vs {y}");
    }
}

/// A nested bundle with bounce sources (`[bake] bounces` with `fine_split`: white cells' planes
/// sharing one stored copy, RGB bounce frames after them) and `[run] sun`'s disks on the GPU: the
/// cut's sources and every source blend as on the CPU, and the disks' light (direct and bounced,
/// summed by `SunFrames::add_all`) added as the GPU's addend gives the sums and the composite of
/// the CPU's blend-then-add. An addend of the wrong size is refused by name.
#[test]
fn gpu_blends_nested_bounce_sources_and_adds_the_suns_as_the_cpu() {
    let ctx = context();
    let dir = tempfile::tempdir().unwrap();
    // With one bounce source per coarse cell, and with their basis (signed frames and weights).
    for basis in [0.0, 0.05] {
        let p = common::nested_bounce(8, 8, basis);
        let b = common::baked(&p, dir.path(), &format!("nb-{basis}.bundle"));
        assert!(b.bounce_sources().is_some() && b.channels() == 3);
        assert_eq!(b.bounce_basis().is_some(), basis > 0.0);
        gpu_nested_bounce_and_suns(&ctx, &p, &b);
    }
}

fn gpu_nested_bounce_and_suns(
    ctx: &GpuContext,
    p: &relight::config::Pipeline,
    b: &relight::bundle::Bundle,
) {
    use relight::light::{CutBudget, choose, every_source};
    use relight::sun::SunFrames;
    let (w, h) = (b.header().width, b.header().height);
    let plan = CompositePlan::new(b);
    let gpu_l = GpuLighting::new(ctx, b, &plan).unwrap();
    let mut frames = GpuFrames::new(ctx, &plan);
    let nf = relight::light::sampling_dome(b).len();
    let energy = relight::prune::cell_energy(b);
    let variation = relight::cut::fine_variation(b);
    // The sun of `sunny:40:60` and a lamp, with colours of their own.
    let sky_disks = relight::env::ProceduralSky::parse("sunny:40:60").unwrap();
    let lamp = relight::env::ProceduralSky::parse("room").unwrap().lamps[0];
    let sun = sky_disks.sun.unwrap();
    let suns = [
        SunFrames::render(&p.camera, &p.scene, b, &sun, 8),
        SunFrames::render(&p.camera, &p.scene, b, &lamp, 8),
    ];
    assert!(suns.iter().all(|s| s.bounced.is_some()), "bounced disks");
    // At their own radiance: the disks outshine the sky's cells (whose brightest is 50).
    let lights = [sun.radiance.as_vec3(), lamp.radiance.as_vec3()];
    let add: Vec<(&SunFrames, Vec3)> = suns.iter().zip(lights).collect();
    let zero = |b: &relight::bundle::Bundle| BlendSums {
        object: vec![[0.0; 3]; b.region().object.len()],
        unshadowed: vec![[0.0; 3]; b.region().influence.len()],
        shadow: vec![[0.0; 3]; b.region().influence.len()],
        object_radiance: Vec::new(),
    };
    let mut addend = zero(b);
    SunFrames::add_all(&add, &mut addend);
    for seed in [1u64, 2] {
        let r = sky(nf, seed);
        let c = choose(
            b,
            &energy,
            &variation,
            relight::prune::Pruning::None,
            CutBudget::Frames(200),
            &r,
        );
        let (all_w, all_kept) = every_source(b, &r);
        for (weights, kept, with_suns) in [
            (&c.weights, &c.report.kept, false),
            (&all_w, &all_kept, false),
            (&c.weights, &c.report.kept, true),
        ] {
            let (mut cpu, mut gpu) = (BlendSums::default(), BlendSums::default());
            blend_into(b, weights, kept, &mut cpu);
            if with_suns {
                SunFrames::add_all(&add, &mut cpu);
            }
            let a = with_suns.then_some(&addend);
            gpu_l.blend_sums(weights, kept, a, &mut gpu).unwrap();
            // The same f32 sums in another order (the addend summed from zero, then added once).
            assert_sums_within(&gpu, &cpu, if with_suns { "suns" } else { "plain" });
            if with_suns {
                // The disks changed the blend (the check above is not of two plain blends).
                let mut plain = BlendSums::default();
                blend_into(b, weights, kept, &mut plain);
                let scale = cpu
                    .unshadowed
                    .iter()
                    .flatten()
                    .fold(0.0f32, |m, v| m.max(v.abs()));
                let moved = plain
                    .unshadowed
                    .iter()
                    .flatten()
                    .zip(cpu.unshadowed.iter().flatten())
                    .filter(|(p, c)| (*p - *c).abs() > 0.1 * scale)
                    .count();
                eprintln!("the disks moved {moved} values by over 10 % of the largest");
                assert!(moved > 1000, "the disks moved {moved} values");
                let mut map = GainMap::default();
                gpu_l
                    .update(weights, kept, a, None, &plan, &mut map)
                    .unwrap();
                let cam: Vec<u8> = (0..3 * w * h)
                    .map(|i| (hash4(6, u64::from(i), seed, 0) % 200) as u8)
                    .collect();
                gpu_within_one_code(&mut frames, &map, seed, &cam, (b, &cpu));
            }
        }
    }
    let mut short = zero(b);
    short.shadow.pop();
    let (weights, _) = every_source(b, &sky(nf, 3));
    let e = gpu_l
        .blend_sums(&weights, &[0], Some(&short), &mut BlendSums::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("addend"), "{e}");
}

/// `relight run` with `[run] sun` on the GPU backend: a lossless run gives every frame within one
/// code of the CPU backend's (the disks traced on the updating thread, their light added to the
/// GPU's blend), and blends the disks as the CPU run does.
#[test]
fn relight_run_with_the_sun_on_the_gpu() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo()
        .add_toml("run.sun", "{ retrace-deg = 0.1, side = 8 }")
        .set("run.day_period_s", 600.0)
        .set_toml("run.sink", "{ kind = \"raw-stdout\" }")
        .text();
    common::write(dir.path(), "sun.toml", &text);
    let [cpu_r, gpu_r] = common::cpu_and_gpu_runs(dir.path(), "sun.toml", 24, (160, 120));
    for r in [&cpu_r, &gpu_r] {
        let mean = r["sun_sources_mean"].as_f64().unwrap();
        assert!(mean > 0.3, "{mean} sources per update: {r}");
    }
    assert_eq!(cpu_r["sun_sources_mean"], gpu_r["sun_sources_mean"]);
}
