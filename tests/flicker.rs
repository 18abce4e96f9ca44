//! Steady light (issue 16): the synthetic sources' sensor noise, the light filter's rule, and the
//! live pipeline's flicker, step response and camera-noise pass-through.

mod common;

use glam::Vec3;
use relight::eval::synth::{FrameNoise, PHOTON_NOISE, READ_NOISE};
use relight::probe::filter::{LightFilter, LightFilterSpec};
use relight::rng::{gaussian, hash4};

fn noisy(cells: usize, sigma: f32, seed: u64, level: f32) -> Vec<Vec3> {
    (0..cells as u64)
        .map(|i| {
            let z = |c| sigma * gaussian(hash4(seed, i, c, 0)) as f32;
            Vec3::new(level + z(0), level + z(1), level + z(2))
        })
        .collect()
}

/// The rule on synthetic weights: noise-free light passes bit for bit; Gaussian noise falls by
/// about √W (the variance of a window of W samples, W = 8: 1/8, measured with the estimate's
/// warm-up and the restarts its false changes make); a step beyond the threshold in one cell
/// passes in one update, exactly; a step of the whole sky too small for any one cell (1.5 σ) is
/// caught by the sky's test and passes at once too; window 1 is the identity.
#[test]
fn the_filter_averages_noise_and_passes_changes() {
    let spec = LightFilterSpec::default();
    // Noise-free: every update unchanged.
    let mut f = LightFilter::new(spec);
    for k in 0..20 {
        let mut x: Vec<Vec3> = (0..50).map(|i| Vec3::splat(1.0 + (i + k) as f32)).collect();
        let want = x.clone();
        f.apply(&mut x);
        assert_eq!(x, want, "noise-free update {k} changed");
    }
    // Noise: 400 cells at 1.0 ± 0.01 for 200 updates; the per-cell variance of the output after
    // the warm-up against the input's.
    let (cells, sigma) = (400, 0.01f32);
    let mut f = LightFilter::new(spec);
    let (mut sum, mut sum2, mut n) = (vec![0f64; cells], vec![0f64; cells], 0f64);
    for k in 0..200u64 {
        let mut x = noisy(cells, sigma, k, 1.0);
        f.apply(&mut x);
        if k >= 20 {
            n += 1.0;
            for (i, v) in x.iter().enumerate() {
                let y = f64::from(relight::color::luminance(*v));
                sum[i] += y;
                sum2[i] += y * y;
            }
        }
    }
    let var: f64 = (0..cells)
        .map(|i| (sum2[i] - sum[i] * sum[i] / n) / (n - 1.0))
        .sum::<f64>()
        / cells as f64;
    // The input's luminance variance: σ² Σ w_c² over the luminance weights.
    let w = [0.2126f64, 0.7152, 0.0722];
    let input = f64::from(sigma).powi(2) * w.iter().map(|x| x * x).sum::<f64>();
    let ratio = var / input;
    eprintln!(
        "filtered variance / input variance = {ratio:.3} (1/(2W − 1) = 0.067); {:?}",
        f.report()
    );
    // The mean runs over the first W updates of a stretch, then on as an exponential average of
    // weight 1/W, whose variance is 1/(2W − 1) of the input's (1/15 at W = 8); restarts (false
    // changes at 4 σ) push it up. Bounds: 0.9× and 2× the ideal.
    let ideal = 1.0 / (2.0 * f64::from(spec.window) - 1.0);
    assert!(
        ratio < 2.0 * ideal,
        "variance ratio {ratio} against {ideal}"
    );
    assert!(
        ratio > 0.9 * ideal,
        "variance ratio {ratio}: below {ideal}, the filter averages too long"
    );
    // A step of 20 σ in one cell: passed in one update.
    let mut x = noisy(cells, sigma, 999, 1.0);
    x[17] += Vec3::splat(0.2);
    let want = x[17];
    f.apply(&mut x);
    assert_eq!(x[17], want, "a large step in one cell was smoothed");
    // The whole sky up by 1.5 σ: no cell alone crosses 4 σ, the sum over 400 does.
    for k in 0..30 {
        let mut x = noisy(cells, sigma, 2000 + k, 1.0);
        f.apply(&mut x);
    }
    let before = f.report().sky_changes;
    let mut x = noisy(cells, sigma, 5000, 1.0 + 1.5 * sigma);
    let want = x.clone();
    f.apply(&mut x);
    assert_eq!(
        f.report().sky_changes,
        before + 1,
        "the sky's step was not seen"
    );
    assert_eq!(x, want, "the sky's step was smoothed");
    // Window 1: the identity.
    let mut off = LightFilter::new(LightFilterSpec::OFF);
    let mut x = noisy(cells, sigma, 1, 1.0);
    let want = x.clone();
    off.apply(&mut x);
    off.apply(&mut x);
    assert_eq!(x, want);
    // Settings out of range are refused with the field.
    for (w, t) in [(0u32, 4.0f32), (601, 4.0), (8, 0.5), (8, f32::NAN)] {
        let e = LightFilterSpec {
            window: w,
            threshold: t,
        }
        .check()
        .unwrap_err();
        assert!(e.contains("light_filter"), "{e}");
    }
}

/// The camera's noise is the stated sensor's: the temporal standard deviation of a code, over
/// many frames, is `σ_code(c)` (measured within 5 %, the estimate's own spread over 4000
/// samples being ≈ 1 %); frames of one seed are equal and of two seeds differ; the probe's noise
/// at an exposure's mid-scale is `σ(x)/x` relative (within 10 %: its 8-bit quantization adds a
/// little). Level 0 adds nothing.
#[test]
fn the_sensor_noise_is_the_stated_sensors() {
    let noise = FrameNoise::new(1.0);
    for c in [40u8, 128, 200] {
        let (mut s, mut s2) = (0f64, 0f64);
        let n = 4000;
        for seed in 0..n {
            let mut b = [c; 8];
            noise.apply_srgb8(&mut b, seed);
            let v = f64::from(b[3]);
            s += v;
            s2 += v * v;
        }
        let sd = ((s2 - s * s / n as f64) / (n - 1) as f64).sqrt();
        // Rounding to codes adds 1/12 of a code² to the variance.
        let want = (f64::from(noise.code_sigma(c)).powi(2) + 1.0 / 12.0).sqrt();
        eprintln!("code {c}: temporal sd {sd:.3} codes, stated {want:.3}");
        assert!(
            (sd / want - 1.0).abs() < 0.05,
            "code {c}: {sd} against {want}"
        );
    }
    // Mid-grey is about 1.2 codes, as the docs say.
    assert!((1.1..1.4).contains(&noise.code_sigma(128)));
    let frame = |seed| {
        let mut b = vec![128u8; 1000];
        noise.apply_srgb8(&mut b, seed);
        b
    };
    assert_eq!(frame(5), frame(5));
    assert_ne!(frame(5), frame(6));
    // The probe: a pixel at a quarter of the longest exposure's full scale.
    let x = 0.25f32;
    let (mut s, mut s2, n) = (0f64, 0f64, 4000);
    for seed in 0..n {
        let mut v = [x; 3];
        noise.apply_bracketed(&mut v, seed);
        s += f64::from(v[1]);
        s2 += f64::from(v[1]).powi(2);
    }
    let mean = s / n as f64;
    let rel = ((s2 - s * s / n as f64) / (n - 1) as f64).sqrt() / mean;
    let want = f64::from(noise.sigma(x) / x);
    eprintln!("probe at {x}: relative sd {rel:.4}, stated {want:.4}");
    assert!((rel / want - 1.0).abs() < 0.1, "{rel} against {want}");
    // Shot noise dominates there: σ(x)/x ≈ PHOTON_NOISE/√x (read noise adds 0.5 % of it).
    let shot = f64::from(PHOTON_NOISE) / f64::from(x).sqrt();
    assert!((want / shot - 1.0).abs() < 0.01 + f64::from(READ_NOISE));
    let none = FrameNoise::new(0.0);
    let mut b = vec![77u8; 64];
    none.apply_srgb8(&mut b, 3);
    assert!(b.iter().all(|&v| v == 77));
}

/// The live pipeline on the small demo under a static sky with the default sensor noise
/// (`relight bench flicker --quick`, shorter): with the filter the flicker is at most 0.2 % in
/// the shadows and on the object (the bound) and at least 2× below the unfiltered one
/// (measured 3.5–3.9×); a cloud halving the sun settles within 300 ms (the bound;
/// measured 6–40 ms) with at most 1 % overshoot (measured 0.1 %); and the unshadowed ground's
/// temporal noise in the composite is the camera's within 5 % (the bound; measured
/// 0.1 %).
#[test]
fn the_filter_steadies_the_live_composite() {
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "b.bundle");
    let calib = relight::calib::parse_probe(
        relight::calib::DEMO_PROBE,
        std::path::Path::new("calib/demo-probe.toml"),
    )
    .unwrap();
    let sampler = relight::probe::ProbeSampler::new(&calib, &p.dome);
    let energy = relight::prune::cell_energy(&bundle);
    let plan = relight::composite::CompositePlan::new(&bundle);
    let day = std::sync::Arc::new(
        relight::eval::synthetic::SyntheticDay::new(
            &p.camera,
            &p.scene,
            p.dome.spec().domain,
            &calib,
            2,
            1e7,
        )
        .unwrap(),
    );
    let setup = relight::eval::flicker::FlickerSetup {
        method: relight::pipeline::Method {
            light_filter: LightFilterSpec::default(),
            ..relight::pipeline::Method::plain(&bundle, &sampler, &energy, &plan)
        },
        day,
    };
    use relight::eval::flicker::run;
    let off = run(&setup, 1, 1.0, None, 5.0).unwrap();
    let on = run(&setup, 8, 1.0, None, 5.0).unwrap();
    let step = run(&setup, 8, 1.0, Some((1.5, 0.5)), 3.0).unwrap();
    eprintln!("{off:?}\n{on:?}\n{step:?}");
    let (f_off, f_on) = (off.flicker.unwrap(), on.flicker.unwrap());
    assert!(
        f_on.shadow_pixels > 100 && f_on.object_pixels > 100,
        "{f_on:?}"
    );
    assert!(f_on.shadow_pct <= 0.2 && f_on.object_pct <= 0.2, "{f_on:?}");
    assert!(
        f_off.shadow_pct >= 2.0 * f_on.shadow_pct && f_off.object_pct >= 2.0 * f_on.object_pct,
        "the filter does not steady it: {f_off:?} against {f_on:?}"
    );
    let ms = step.step_response_ms.expect("the step settled");
    assert!(ms <= 300.0, "step response {ms} ms");
    assert!(step.overshoot.unwrap() <= 0.01, "{step:?}");
    for r in [&off, &on] {
        let (composite, camera) = r.ground_noise_codes;
        assert!(camera > 0.5, "the camera has no noise: {r:?}");
        assert!(
            (composite / camera - 1.0).abs() <= 0.05,
            "ground noise {composite} against the camera's {camera}"
        );
    }
}

/// The filter's state lives in the stage's update state, not in the probe source: a source that
/// reconnects (a new source, its sequence numbers and clock from 0 again) feeds the same state,
/// which goes on filtering at once — its first update after the switch is filtered (differs from
/// the unfiltered light), where a fresh state's first update is the raw light.
#[test]
fn the_filter_state_survives_a_probe_reconnect() {
    use relight::pipeline::{Lighting, ProbeImage, ProbeSource};
    let s = common::stream::setup();
    let day = std::sync::Arc::new(
        relight::eval::synthetic::SyntheticDay::new(
            &s.pipeline.camera,
            &s.pipeline.scene,
            s.pipeline.dome.spec().domain,
            &relight::calib::parse_probe(
                relight::calib::DEMO_PROBE,
                std::path::Path::new("calib/demo-probe.toml"),
            )
            .unwrap(),
            2,
            1e7,
        )
        .unwrap(),
    );
    let plain = common::stream::method(&s);
    let m = relight::pipeline::Method {
        light_filter: LightFilterSpec::default(),
        ..plain
    };
    let noise = Some(std::sync::Arc::new(FrameNoise::new(1.0)));
    let source = |level: f32| {
        relight::eval::synthetic::SyntheticProbe::new(day.clone(), 1000.0)
            .unwrap()
            .with_noise(noise.clone().filter(|_| level > 0.0))
    };
    let (w, h) = source(1.0).size();
    let mut img = ProbeImage::new(w, h);
    // Whether `m` with `state` filtered this frame: its gains against the unfiltered update's.
    let filtered = |state: &mut relight::pipeline::UpdateState, img: &ProbeImage| {
        let (mut a, mut b) = (Lighting::default(), Lighting::default());
        m.update(img, state, &mut a).unwrap();
        plain.update(img, &mut plain.new_state(), &mut b).unwrap();
        a.gain.gains != b.gain.gains
    };
    let mut state = m.new_state();
    let mut probe = source(1.0);
    for _ in 0..20 {
        assert!(probe.next(&mut img).unwrap());
        filtered(&mut state, &img);
    }
    // The source reconnects: a new one, from sequence number 0.
    let mut probe = source(1.0);
    assert!(probe.next(&mut img).unwrap());
    assert!(
        filtered(&mut state, &img),
        "the first update after the reconnect was not filtered"
    );
    // A fresh state (what a reset would be) passes its first frame raw: the check can fail.
    assert!(!filtered(&mut m.new_state(), &img));
    let report = state.filter_report();
    eprintln!("{report:?}");
    assert_eq!(report.updates, 21, "one state saw both sources");
    assert_eq!(
        report.sky_changes, 0,
        "the reconnect looked like a change of the sky"
    );
}

/// The live meter's watched pixels (`pipeline::flicker::watched_pixels`, two counting passes)
/// are the shadowed and object sets of `pixel_sets`, strided by `strided`, as byte offsets: on
/// the small demo's gain map under a sunny sky (shadows and object both present), with a cap
/// above both sets (every pixel kept) and caps that stride them (7, 100, 1000).
#[test]
fn the_watched_pixels_are_the_strided_sets() {
    use relight::composite::{CompositePlan, Compositor, GainMap};
    use relight::pipeline::flicker::{pixel_sets, strided, watched_pixels};
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let b = common::baked(&p, dir.path(), "demo.bundle");
    let sky = relight::env::open_environment("sunny:40:60").unwrap();
    let r = relight::eval::bounces::cell_radiance(sky.as_ref(), b.dome());
    let sums = common::blend_all(&b, &r);
    let plan = CompositePlan::new(&b);
    let mut map = GainMap::default();
    Compositor::default()
        .gain_map(&plan, &b, &sums, &mut map)
        .unwrap();
    let sets = pixel_sets(&plan, &map);
    assert!(
        sets.shadowed.len() > 100 && sets.object.len() > 100,
        "{} shadowed, {} object pixels",
        sets.shadowed.len(),
        sets.object.len()
    );
    for cap in [7usize, 100, 1000, 1 << 20] {
        let bytes = |v: &Vec<usize>| -> Vec<usize> {
            strided(v.clone(), cap).into_iter().map(|p| 3 * p).collect()
        };
        let want = [bytes(&sets.shadowed), bytes(&sets.object)];
        assert_eq!(watched_pixels(&plan, &map, cap), want, "cap {cap}");
    }
}
