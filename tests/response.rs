//! HDR probes from bracketed exposures (issue 27, paper §2.1): the response curve recovered from
//! synthetic brackets through a known camera response that is not sRGB (an S-curve with a knee
//! and a clip), and the bracket merged into radiance, against the truth the brackets were made
//! from — a sunny sky rendered through the demo probe, the sun's disk integrated exactly.

mod common;

use relight::calib::response::{
    Exposure, MID_CODE, RecoverSettings, ResponseCurve, merge, recover,
};
use relight::calib::{DEMO_PROBE, ProbeCalib, parse_probe};
use relight::probe::{ProbeFrame, ProbeSampler};
use std::path::Path;

/// The camera's response, exposure → code in [0, 1] before quantizing: a logistic in log
/// exposure (an S-curve: a toe, a straight middle, a shoulder), then a knee at 0.8 above which
/// the slope halves, then the sensor's clip at 0.84 (code 255 from there up).
fn response(x: f64) -> f64 {
    let s = x.powf(1.3) / (x.powf(1.3) + 1.0);
    let knee = if s < 0.8 { s } else { 0.8 + 0.5 * (s - 0.8) };
    (knee / 0.84).min(1.0)
}

/// The exposure at which the (noiseless) response gives code `z`: its inverse at `z/255`.
fn true_inverse(z: usize) -> f64 {
    let target = z as f64 / 255.0;
    let (mut lo, mut hi) = (1e-9f64, 1e9f64);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if response(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo * hi).sqrt()
}

/// A deterministic uniform number in [−0.5, 0.5) from `k` (a hash: the sensor's dither).
fn dither(k: u64) -> f64 {
    let mut x = k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

struct Brackets {
    calib: ProbeCalib,
    /// The truth, linear radiance.
    hdr: Vec<f32>,
    /// Exposure times, longest first, and each exposure's codes.
    times: Vec<f64>,
    frames: Vec<Vec<u8>>,
}

/// The sunny sky through the demo probe, exposed at a camera's shutter stops from the longest,
/// which puts the sky's median at mid-grey, to the one that puts the sun's brightest pixel below
/// the knee. Quantized with half a code of dither.
fn brackets() -> Brackets {
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    let env = relight::env::open_environment("sunny:40:60").unwrap();
    let hdr = relight::eval::synth::render_probe(env.as_ref(), &calib, 2);
    let mut lit: Vec<f32> = hdr.iter().copied().filter(|v| *v > 0.0).collect();
    lit.sort_by(f32::total_cmp);
    let (median, top) = (f64::from(lit[lit.len() / 2]), f64::from(lit[lit.len() - 1]));
    // The longest exposure saturates nearly all the sky (its median at x = 10, code 255), so
    // that the bracket's codes span 0–255 over the sky; the rest step down to the sun.
    // The longest exposure saturates nearly all the sky (its median at x = 10, code 255), the
    // shortest leaves the sun's brightest pixel below the knee.
    let mut n = 1;
    while response(top * stops(10.0 / median, n)[n - 1]) > 0.7 {
        n += 1;
    }
    let times = stops(10.0 / median, n);
    let frames = expose(&hdr, &times);
    Brackets {
        calib,
        hdr,
        times,
        frames,
    }
}

/// A camera's shutter stops from `longest` down, n of them: 1/30, 1/100, 1/300, 1/1000 …,
/// ratios of 3 and 10/3 in turn. (Ratios that are all powers of one number leave the curve
/// undetermined by a function periodic in log exposure: see `relight::calib::response`.)
fn stops(longest: f64, n: usize) -> Vec<f64> {
    let mut times = vec![longest];
    while times.len() < n {
        let step = if times.len() % 2 == 1 {
            3.0
        } else {
            10.0 / 3.0
        };
        times.push(times[times.len() - 1] / step);
    }
    times
}

/// Quantize `hdr` exposed for each of `times` through [`response`], half a code of dither.
fn expose(hdr: &[f32], times: &[f64]) -> Vec<Vec<u8>> {
    times
        .iter()
        .enumerate()
        .map(|(j, t)| {
            hdr.iter()
                .enumerate()
                .map(|(k, v)| {
                    let code =
                        255.0 * response(f64::from(*v) * t) + dither((j as u64) << 32 | k as u64);
                    code.round().clamp(0.0, 255.0) as u8
                })
                .collect()
        })
        .collect()
}

/// What a user points the camera at to calibrate its response (Debevec & Malik's advice: a still
/// scene of widely varied radiance): a step wedge of 64 grey patches over three decades, each
/// patch's texture varying its radiance by ±25 %, 256×256, bracketed by 8 shutter stops from the
/// one that saturates the brightest patch's darkest texels.
fn wedge() -> (Vec<f32>, Vec<f64>, Vec<Vec<u8>>) {
    let (w, h) = (256usize, 256usize);
    let hdr: Vec<f32> = (0..w * h * 3)
        .map(|k| {
            let (p, c) = (k / 3, k % 3);
            let (x, y) = (p % w, p / w);
            let patch = (y / 32) * 8 + x / 32;
            let level = 1e-3f64 * 1000f64.powf(patch as f64 / 63.0);
            let texture = 1.0 + 0.25 * (2.0 * dither(0xD1CE << 32 | p as u64));
            let tint = [1.0, 0.9, 0.8][c];
            (level * texture * tint) as f32
        })
        .collect();
    let times = stops(20.0, 8);
    let frames = expose(&hdr, &times);
    (hdr, times, frames)
}

fn exposures(b: &Brackets) -> Vec<Exposure<'_>> {
    as_exposures(&b.frames, &b.times)
}

/// Frames and their times as the recovery and the merge take them.
fn as_exposures<'a>(frames: &'a [Vec<u8>], times: &[f64]) -> Vec<Exposure<'a>> {
    frames
        .iter()
        .zip(times)
        .map(|(f, t)| Exposure {
            rgb: f,
            seconds: *t,
        })
        .collect()
}

/// The largest relative error of `curve` against the true inverse over codes 10–245, both scaled
/// to 1 at the mid code.
fn curve_error(curve: &ResponseCurve) -> f64 {
    let truth_mid = true_inverse(MID_CODE);
    (10..=245)
        .flat_map(|z| {
            let truth = true_inverse(z) / truth_mid;
            curve
                .linear
                .iter()
                .map(move |row| (f64::from(row[z]) / f64::from(row[MID_CODE]) / truth - 1.0).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_response_is_recovered_and_the_bracket_merges_to_the_truth() {
    let b = brackets();
    let e = exposures(&b);
    eprintln!("{} exposures: {:?}", e.len(), b.times);
    assert!(e.len() >= 5, "the sun needs a bracket of its own");
    let (_, wedge_times, wedge_frames) = wedge();
    let wedge = as_exposures(&wedge_frames, &wedge_times);
    let curve = recover(&wedge, RecoverSettings::default()).unwrap();
    let err = curve_error(&curve);
    // sRGB read as the response would be off by tens of percent: the test can tell.
    let srgb_err = curve_error(&ResponseCurve::srgb());
    eprintln!(
        "recovered curve: max error {:.3} % over codes 10-245 (sRGB: {:.1} %)",
        100.0 * err,
        100.0 * srgb_err
    );
    assert!(srgb_err > 0.2, "{srgb_err}");
    // The bound.
    assert!(err < 0.02, "{err}");

    // The merged bracket, up to the curve's scale (one number: f⁻¹(128) = 1 fixes it), against
    // the truth per dome cell and in all.
    let mut merged = Vec::new();
    merge(&e, &curve, &mut merged).unwrap();
    let dome = &common::small_demo().dome;
    let sampler = ProbeSampler::new(&b.calib, dome);
    fn frame(d: &[f32]) -> ProbeFrame<'_> {
        ProbeFrame::Linear {
            width: 512,
            height: 512,
            data: d,
        }
    }
    let truth = sampler.sample(&frame(&b.hdr)).unwrap().radiance;
    let got = sampler.sample(&frame(&merged)).unwrap().radiance;
    let mut ratios: Vec<f64> = truth
        .iter()
        .zip(&got)
        .filter(|(t, _)| t.y > 0.0)
        .map(|(t, g)| f64::from(g.y / t.y))
        .collect();
    ratios.sort_by(f64::total_cmp);
    let scale = ratios[ratios.len() / 2];
    let (mut worst, mut energy_t, mut energy_g, mut sun_cell) = (0.0f64, 0.0f64, 0.0f64, 0);
    let omega = sampler.observed_solid_angle();
    for (c, (t, g)) in truth.iter().zip(&got).enumerate() {
        for k in 0..3 {
            let (t, g) = (f64::from(t[k]), f64::from(g[k]) / scale);
            if t > 0.0 {
                worst = worst.max((g / t - 1.0).abs());
            }
            energy_t += omega[c] * t;
            energy_g += omega[c] * g;
        }
        if t.y > truth[sun_cell].y {
            sun_cell = c;
        }
    }
    let sun = f64::from(got[sun_cell].y) / scale / f64::from(truth[sun_cell].y) - 1.0;
    let energy = energy_g / energy_t - 1.0;
    eprintln!(
        "merged: worst cell {:.2} %, the sun's cell {:+.2} %, all the light {:+.2} % (the sun's \
         cell holds {:.0} % of it)",
        100.0 * worst,
        100.0 * sun,
        100.0 * energy,
        100.0 * omega[sun_cell] * f64::from(truth[sun_cell].element_sum()) / energy_t
    );
    // The bound, 3 %, on every cell and channel, the sun's included.
    assert!(worst < 0.03, "{worst}");
    assert!(sun.abs() < 0.03 && energy.abs() < 0.03, "{sun} {energy}");
}

fn write_bracket(dir: &Path, frames: &[Vec<u8>], times: &[f64], (w, h): (u32, u32)) {
    std::fs::create_dir_all(dir).unwrap();
    let mut sidecar = String::from("# name seconds\n");
    for (j, (f, t)) in frames.iter().zip(times).enumerate() {
        let name = format!("e{j}.png");
        relight::image_io::write_png_bytes(&dir.join(&name), w, h, f).unwrap();
        sidecar += &format!("{name} {t}\n");
    }
    std::fs::write(dir.join(relight::io::bracket::SIDECAR), sidecar).unwrap();
}

/// `relight calib response DIR --calib probe.toml` as a user runs it: the wedge's bracket as
/// PNGs with their times beside them; the curve written, the calibration pointed at it and
/// loading with it, within the bound; a ±2 EV bracket is warned of.
#[test]
fn calib_response_writes_the_curve_and_points_the_calibration_at_it() {
    let dir = tempfile::tempdir().unwrap();
    let (_, times, frames) = wedge();
    let bracket = dir.path().join("bracket");
    write_bracket(&bracket, &frames, &times, (256, 256));
    let calib = dir.path().join("probe.toml");
    std::fs::write(&calib, DEMO_PROBE).unwrap();
    let out = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "response"])
        .arg(&bracket)
        .arg("--calib")
        .arg(&calib)
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    eprintln!("{stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
    let loaded = relight::calib::load_probe(&calib).unwrap();
    let curve = loaded.response.expect("the calibration names the curve");
    assert_eq!(
        curve,
        ResponseCurve::read_csv(&bracket.join("response.csv")).unwrap()
    );
    assert!(curve_error(&curve) < 0.02, "{}", curve_error(&curve));
    // Four of the frames, 4x apart in time (±2 EV): warned of.
    let ev2 = dir.path().join("ev2");
    let picked: Vec<usize> = vec![0, 2, 4, 6];
    let t: Vec<f64> = picked
        .iter()
        .map(|&j| times[0] / 4f64.powi(j as i32 / 2))
        .collect();
    let (hdr, _, _) = wedge();
    write_bracket(&ev2, &expose(&hdr, &t), &t, (256, 256));
    let out = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "response"])
        .arg(&ev2)
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(
        stderr.contains("warning") && stderr.contains("power of 4.000"),
        "{stderr}"
    );
    // Times that do not match the frames.
    let out = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .args(["calib", "response"])
        .arg(&ev2)
        .args(["--times", "1/30,1/100"])
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(stderr.contains("2 exposure times for 4 frames"), "{stderr}");
}

/// A probe image sequence whose frames cycle through a bracket (`exposures = [...]`): each
/// complete bracket comes out as one linear frame, the merge of its exposures; a sequence that
/// ends inside a bracket says how many frames were lost.
#[test]
fn a_bracketed_probe_source_merges_each_bracket() {
    use relight::pipeline::{Pace, ProbeData, ProbeImage, ProbeSource};
    let b = brackets();
    let curve = ResponseCurve::srgb();
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("probe");
    std::fs::create_dir_all(&seq).unwrap();
    let n = b.frames.len();
    // Two brackets and two frames of a third.
    for k in 0..2 * n + 2 {
        relight::image_io::write_png_bytes(
            &seq.join(format!("f{k}.png")),
            512,
            512,
            &b.frames[k % n],
        )
        .unwrap();
    }
    let inner = relight::io::ImagesProbe::open(&seq, 30.0, None, Pace::Fast, false).unwrap();
    let mut probe =
        relight::io::bracket::BracketedProbe::new(Box::new(inner), &b.times, curve.clone())
            .unwrap();
    let mut expect = Vec::new();
    merge(&exposures(&b), &curve, &mut expect).unwrap();
    let mut img = ProbeImage::new(512, 512);
    for bracket in 0..2 {
        assert!(probe.next(&mut img).unwrap());
        assert_eq!(img.seq, bracket);
        let ProbeData::Linear(v) = &img.data else {
            panic!("a merged bracket is linear")
        };
        assert_eq!(v, &expect, "bracket {bracket}");
    }
    assert!(!probe.next(&mut img).unwrap());
    let w = probe.warnings().join(" ");
    assert!(
        w.contains(&format!("2 frames into a bracket of {n}")),
        "{w}"
    );
    assert!(
        probe
            .describe()
            .contains(&format!("brackets of {n} exposures"))
    );
}

/// With `RELIGHT_BRACKETS_DIR` set, the test's brackets, truths and relight's results are written
/// there for `benches/opencv_response.py`, which runs OpenCV's `CalibrateDebevec`,
/// `CalibrateRobertson` and `MergeDebevec` on the same brackets (docs/numbers-response.md).
#[test]
fn write_the_brackets_for_opencv_when_asked() {
    let Some(out) = std::env::var_os("RELIGHT_BRACKETS_DIR") else {
        return;
    };
    let out = Path::new(&out);
    let (_, wedge_times, wedge_frames) = wedge();
    write_bracket(&out.join("wedge"), &wedge_frames, &wedge_times, (256, 256));
    let b = brackets();
    write_bracket(&out.join("sky"), &b.frames, &b.times, (512, 512));
    let wedge = as_exposures(&wedge_frames, &wedge_times);
    let curve = recover(&wedge, RecoverSettings::default()).unwrap();
    curve.write_csv(&out.join("relight-response.csv")).unwrap();
    let truth: String = (0..256)
        .map(|z| format!("{z},{}\n", true_inverse(z) / true_inverse(MID_CODE)))
        .collect();
    std::fs::write(
        out.join("true-response.csv"),
        format!("code,linear\n{truth}"),
    )
    .unwrap();
    let mut merged = Vec::new();
    merge(&exposures(&b), &curve, &mut merged).unwrap();
    let raw = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    std::fs::write(out.join("sky-truth.f32"), raw(&b.hdr)).unwrap();
    std::fs::write(out.join("sky-relight.f32"), raw(&merged)).unwrap();
}
