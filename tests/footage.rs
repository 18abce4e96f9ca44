//! Footage in and out (issue 27): the synthetic day's camera and probe as a relight recording, as
//! PNG sequences and as video files made by ffmpeg, each run through the pipeline (lossless) to
//! the same composites; `relight run` on video files as a user runs it; every bad input named.
//! Needs ffmpeg on PATH (`.ci/run` installs Debian's).

mod common;

use common::stream::{KeepAll, Setup, setup};
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::eval::synthetic::{SyntheticCamera, SyntheticProbe};
use relight::io::{ImagesCamera, ImagesProbe, VideoCamera, VideoProbe};
use relight::pipeline::{
    CameraSource, Limits, Method, Pace, Policy, ProbeData, ProbeImage, ProbeSource, Recorder,
    ReplayCamera, ReplayProbe, RunReport, VideoFrame, run,
};
use relight::probe::ProbeSampler;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Camera and probe rates: frame times exact in any container's time base (Matroska's is 1 ms).
const CAMERA_FPS: f64 = 25.0;
const PROBE_FPS: f64 = 5.0;
const CAMERA_FRAMES: usize = 20;
const PROBE_FRAMES: usize = 4;

/// The synthetic day's frames written every way: `camera/`, `probe/` (PNG sequences),
/// `rec/` (a relight recording), and the videos ffmpeg makes from the PNGs.
struct Footage {
    dir: tempfile::TempDir,
    /// The probe's 8-bit frames are `encode(exposure · radiance)`.
    exposure: f32,
}

impl Footage {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

fn ts(k: usize, fps: f64) -> u64 {
    (k as f64 / fps * 1e9).round() as u64
}

fn ffmpeg(args: &[&str], dir: &Path) {
    let out = Command::new("ffmpeg")
        .current_dir(dir)
        .args(["-hide_banner", "-loglevel", "error", "-y"])
        .args(args)
        .output()
        .expect("ffmpeg on PATH (apt-get install ffmpeg)");
    assert!(out.status.success(), "ffmpeg {args:?}: {out:?}");
}

fn footage(s: &Setup) -> Footage {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut cam = SyntheticCamera::new(s.day.clone(), 1000.0).unwrap();
    let mut probe = SyntheticProbe::new(s.day.clone(), 1000.0).unwrap();
    let (cw, ch) = cam.size();
    let (pw, ph) = probe.size();
    let mut rec = Recorder::create(&d.join("rec"), (cw, ch), (pw, ph)).unwrap();
    for sub in ["camera", "probe"] {
        std::fs::create_dir_all(d.join(sub)).unwrap();
    }
    let mut f = VideoFrame::new(cw, ch);
    for k in 0..CAMERA_FRAMES {
        assert!(cam.next(&mut f).unwrap());
        f.timestamp_ns = ts(k, CAMERA_FPS);
        rec.camera(&f).unwrap();
        relight::image_io::write_png_bytes(&d.join(format!("camera/f{k}.png")), cw, ch, &f.data)
            .unwrap();
    }
    let encoder = relight::color::Srgb8Encoder::default();
    let mut exposure = 0.0;
    let mut img = ProbeImage::new(pw, ph);
    for k in 0..PROBE_FRAMES {
        assert!(probe.next(&mut img).unwrap());
        let ProbeData::Linear(v) = &img.data else {
            panic!("the synthetic probe is linear")
        };
        if k == 0 {
            // The sky below 0.8 of full scale (its 99th percentile), the sun saturated, as an
            // 8-bit camera set for the sky records it.
            let mut sorted = v.clone();
            sorted.sort_by(f32::total_cmp);
            exposure = 0.8 / sorted[sorted.len() * 99 / 100];
        }
        let bytes: Vec<u8> = v.iter().map(|x| encoder.encode(exposure * x)).collect();
        relight::image_io::write_png_bytes(&d.join(format!("probe/f{k}.png")), pw, ph, &bytes)
            .unwrap();
        let mut p8 = img.clone();
        p8.data = ProbeData::Srgb8(bytes);
        p8.timestamp_ns = ts(k, PROBE_FPS);
        rec.probe(&p8).unwrap();
    }
    drop(rec);
    for (sub, fps) in [("camera", "25"), ("probe", "5")] {
        let input = ["-framerate", fps, "-i", &format!("{sub}/f%d.png")];
        let lossless = format!("{sub}-lossless.mkv");
        let playable = format!("{sub}.mp4");
        ffmpeg(
            &[&input[..], &["-c:v", "libx264rgb", "-qp", "0", &lossless]].concat(),
            d,
        );
        ffmpeg(
            &[
                &input[..],
                &[
                    "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18", &playable,
                ],
            ]
            .concat(),
            d,
        );
    }
    Footage { dir, exposure }
}

/// The probe sampler for the 8-bit probe frames: the demo probe with the exposure undone.
fn sampler(s: &Setup, f: &Footage) -> ProbeSampler {
    let k = 1.0 / f.exposure;
    let text = format!("{DEMO_PROBE}\n[radiometry]\nscale = [{k}, {k}, {k}]\n");
    let calib = parse_probe(&text, Path::new("calib/footage-probe.toml")).unwrap();
    ProbeSampler::new(&calib, &s.pipeline.dome)
}

fn composites(
    s: &Setup,
    sampler: &ProbeSampler,
    camera: Box<dyn CameraSource>,
    probe: Box<dyn ProbeSource>,
) -> (Vec<Vec<u8>>, RunReport) {
    let sink = KeepAll::default();
    let method = Method::plain(&s.bundle, sampler, &s.energy, &s.plan);
    let report = run(
        &method,
        camera,
        probe,
        Box::new(sink.clone()),
        Policy::Lossless,
        Limits::default(),
        2,
    )
    .unwrap();
    let written = sink.written();
    let seqs: Vec<u64> = written.iter().map(|w| w.0).collect();
    assert_eq!(
        seqs,
        (0..CAMERA_FRAMES as u64).collect::<Vec<_>>(),
        "every frame, in order"
    );
    (written.into_iter().map(|w| w.1).collect(), report)
}

/// Mean and largest absolute difference in codes between two frame lists.
fn difference(a: &[Vec<u8>], b: &[Vec<u8>]) -> (f64, u8) {
    let (mut sum, mut n, mut max) = (0u64, 0u64, 0u8);
    for (x, y) in a.iter().zip(b) {
        for (p, q) in x.iter().zip(y) {
            let d = p.abs_diff(*q);
            sum += u64::from(d);
            max = max.max(d);
            n += 1;
        }
    }
    (sum as f64 / n.max(1) as f64, max)
}

#[test]
fn footage_replays_to_the_same_composites_as_the_recording() {
    let s = setup();
    let f = footage(&s);
    let sampler = sampler(&s, &f);
    let fast = Pace::Fast;
    let (replayed, _) = composites(
        &s,
        &sampler,
        Box::new(ReplayCamera::open(&f.path("rec"), fast, false).unwrap()),
        Box::new(ReplayProbe::open(&f.path("rec"), fast, false).unwrap()),
    );
    // The object is there: the composites are not the camera frames.
    let camera_png: Vec<Vec<u8>> = (0..CAMERA_FRAMES)
        .map(|k| {
            image::open(f.path(&format!("camera/f{k}.png")))
                .unwrap()
                .to_rgb8()
                .into_raw()
        })
        .collect();
    assert!(difference(&replayed, &camera_png).0 > 0.1);
    let times = f.path("camera-times.txt");
    std::fs::write(
        &times,
        (0..CAMERA_FRAMES)
            .map(|k| format!("{}\n", k as f64 / CAMERA_FPS))
            .collect::<String>(),
    )
    .unwrap();
    // An image sequence: the same frames exactly (its camera timed by a sidecar, its probe by
    // its rate).
    let (images, report) = composites(
        &s,
        &sampler,
        Box::new(ImagesCamera::open(&f.path("camera"), 1.0, Some(&times), fast, false).unwrap()),
        Box::new(ImagesProbe::open(&f.path("probe"), PROBE_FPS, None, fast, false).unwrap()),
    );
    assert!(report.camera_source.contains("20 frames"), "{report:?}");
    assert_eq!(
        images, replayed,
        "an image sequence gives the recording's composites"
    );
    // A lossless video (RGB H.264 at QP 0): exactly too.
    let (lossless, report) = composites(
        &s,
        &sampler,
        Box::new(VideoCamera::open(&f.path("camera-lossless.mkv"), fast, false).unwrap()),
        Box::new(VideoProbe::open(&f.path("probe-lossless.mkv"), fast, false).unwrap()),
    );
    assert!(
        report.camera_source.contains("camera-lossless.mkv")
            && report.probe_source.contains("probe-lossless.mkv"),
        "{report:?}"
    );
    // The one warning is the probe path's check (issue 32): the probe's 8-bit frames clip the sun,
    // so its light misses most of the sunlight the camera sees (measured: the camera reads 2.2–4.5×
    // the light's prediction on the unshadowed floor). The composites are the recording's all
    // the same.
    assert!(
        report.warnings.len() == 1 && report.warnings[0].contains("camera's gain"),
        "{:?}",
        report.warnings
    );
    let g = report.camera_gain.expect("measured");
    assert!(
        !g.tracked && !g.holds_calibration && g.min[1] > 2.0,
        "{g:?}"
    );
    assert_eq!(
        lossless, replayed,
        "a lossless video gives the recording's composites"
    );
    // A playable video (4:2:0 at CRF 18): within what the codec lost. The camera's own loss is
    // measured on the same frames; the composites may differ by it, plus what the probe's loss
    // does to the light (a shift of the whole frame's shading).
    let (playable, _) = composites(
        &s,
        &sampler,
        Box::new(VideoCamera::open(&f.path("camera.mp4"), fast, false).unwrap()),
        Box::new(VideoProbe::open(&f.path("probe.mp4"), fast, false).unwrap()),
    );
    let mut decoded = Vec::new();
    let mut cam = VideoCamera::open(&f.path("camera.mp4"), fast, false).unwrap();
    let mut frame = VideoFrame::new(160, 120);
    while cam.next(&mut frame).unwrap() {
        decoded.push(frame.data.clone());
    }
    let codec = difference(&decoded, &camera_png);
    let composite = difference(&playable, &replayed);
    eprintln!(
        "codec loss on the camera frames: mean {:.3} codes, max {}; on the composites: mean \
         {:.3}, max {}",
        codec.0, codec.1, composite.0, composite.1
    );
    assert!(codec.0 > 0.0, "a lossy codec loses something");
    // Measured: codec 1.51 codes mean (max 12), composites 1.46 (max 11): the composite's loss
    // is the camera's (the gain map scales it, the object's pixels replace some), the probe's
    // loss adding little. Bound: 1.25x the camera's mean.
    assert!(
        composite.0 < 1.25 * codec.0,
        "{composite:?} vs the codec's {codec:?}"
    );
}

/// A pipeline file of the small demo in `dir` whose `[run]` has this policy, camera, probe and
/// sink (TOML values), with the 8-bit probe's calibration beside it.
fn pipeline(
    dir: &Path,
    f: &Footage,
    policy: &str,
    camera: &str,
    probe: &str,
    sink: &str,
) -> PathBuf {
    let k = 1.0 / f.exposure;
    std::fs::write(
        dir.join("probe.toml"),
        format!("{DEMO_PROBE}\n[radiometry]\nscale = [{k}, {k}, {k}]\n"),
    )
    .unwrap();
    let text = common::Fixture::small_demo()
        .add("run.probe_calib", "probe.toml")
        .set("run.policy", policy)
        .set_toml("run.camera", camera)
        .set_toml("run.probe", probe)
        .set_toml("run.sink", sink)
        .text();
    common::write(dir, "footage.toml", &text)
}

fn relight(dir: &Path) -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("relight").unwrap();
    c.current_dir(dir);
    c
}

/// `relight run` with a video camera and a video probe, paced by the files' own timestamps (as
/// live), into a video file: it holds the files' rate, drops nothing, names the files in its
/// report, and the video it writes has every frame.
#[test]
fn relight_run_on_video_files_holds_their_rate_and_writes_a_video() {
    let s = setup();
    let f = footage(&s);
    let d = f.dir.path();
    let p = pipeline(
        d,
        &f,
        "live",
        "{ kind = \"video\", path = \"camera.mp4\", pace = \"timestamps\" }",
        "{ kind = \"video\", path = \"probe.mp4\", pace = \"timestamps\" }",
        "{ kind = \"video\", path = \"out/composites.mp4\", fps = 25.0 }",
    );
    let out = relight(d)
        .arg("run")
        .arg(&p)
        .args(["--report", "run.json"])
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    eprintln!("{stderr}");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run.json")).unwrap()).unwrap();
    assert!(
        r["camera_source"].as_str().unwrap().contains("camera.mp4")
            && r["probe_source"].as_str().unwrap().contains("probe.mp4"),
        "{r}"
    );
    assert!(
        stderr.contains("camera: video") && stderr.contains("camera.mp4"),
        "{stderr}"
    );
    assert_eq!(r["frames_in"], CAMERA_FRAMES as u64, "{r}");
    assert_eq!(r["frames_out"], CAMERA_FRAMES as u64, "{r}");
    // 20 frames at 25 fps: the first to the last is 19 intervals, 0.76 s. Paced by the file it
    // comes in at 25 fps; the bound of 10 % is what a shared 2-core machine's scheduling can
    // cost one 40 ms interval in 19.
    let fps = r["fps_in"].as_f64().unwrap();
    assert!((fps - CAMERA_FPS).abs() < 0.1 * CAMERA_FPS, "{fps} fps in");
    let fps = r["fps_out"].as_f64().unwrap();
    assert!((fps - CAMERA_FPS).abs() < 0.1 * CAMERA_FPS, "{fps} fps out");
    let info = relight::io::probe_video(&d.join("out/composites.mp4")).unwrap();
    assert_eq!((info.width, info.height), (160, 120));
    assert_eq!(info.frames, Some(CAMERA_FRAMES as u64), "{info:?}");
}

/// Every bad input is named: a missing file, a file ffmpeg cannot read, ffmpeg absent, a stream
/// of another size than the calibration, a file cut short (its lost frames in the report).
#[test]
fn bad_footage_is_refused_or_reported_by_name() {
    let s = setup();
    let f = footage(&s);
    let d = f.dir.path();
    let probe = "{ kind = \"images\", path = \"probe\", fps = 5.0, pace = \"fast\" }";
    let run = |camera: &str| {
        let p = pipeline(d, &f, "lossless", camera, probe, "{ kind = \"null\" }");
        relight(d)
            .arg("run")
            .arg(&p)
            .args(["--report", "run.json"])
            .assert()
    };
    let stderr = |a: &assert_cmd::assert::Assert| {
        String::from_utf8_lossy(&a.get_output().stderr).into_owned()
    };
    // Missing.
    let a = run("{ kind = \"video\", path = \"nowhere.mp4\" }").failure();
    let e = stderr(&a);
    assert!(
        e.contains("nowhere.mp4") && e.contains("No such file"),
        "{e}"
    );
    // Not a video.
    std::fs::write(d.join("junk.mp4"), b"not a video at all, just some bytes").unwrap();
    let a = run("{ kind = \"video\", path = \"junk.mp4\" }").failure();
    let e = stderr(&a);
    assert!(
        e.contains("junk.mp4") && e.contains("ffprobe cannot read it"),
        "{e}"
    );
    // Another size than the camera's calibration (160x120).
    ffmpeg(
        &[
            "-i",
            "camera.mp4",
            "-vf",
            "scale=320:240",
            "-c:v",
            "libx264",
            "big.mp4",
        ],
        d,
    );
    let a = run("{ kind = \"video\", path = \"big.mp4\" }").failure();
    let e = stderr(&a);
    assert!(
        e.contains("big.mp4") && e.contains("320x240") && e.contains("160x120"),
        "{e}"
    );
    // ffmpeg absent.
    let p = pipeline(
        d,
        &f,
        "lossless",
        "{ kind = \"video\", path = \"camera.mp4\" }",
        probe,
        "{ kind = \"null\" }",
    );
    let a = relight(d)
        .env("RELIGHT_FFPROBE", "/nonexistent/ffprobe")
        .arg("run")
        .arg(&p)
        .assert()
        .failure();
    let e = stderr(&a);
    assert!(
        e.contains("camera.mp4") && e.contains("apt-get install ffmpeg"),
        "{e}"
    );
    // Cut short: the first half of a Matroska file (its index lost with the rest), every frame
    // a key frame so that the half holds whole frames.
    ffmpeg(
        &[
            "-framerate",
            "25",
            "-i",
            "camera/f%d.png",
            "-c:v",
            "libx264rgb",
            "-qp",
            "0",
            "-g",
            "1",
            "intra.mkv",
        ],
        d,
    );
    let bytes = std::fs::read(d.join("intra.mkv")).unwrap();
    std::fs::write(d.join("cut.mkv"), &bytes[..bytes.len() / 2]).unwrap();
    run("{ kind = \"video\", path = \"cut.mkv\", pace = \"fast\" }").success();
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run.json")).unwrap()).unwrap();
    let frames = r["frames_out"].as_u64().unwrap();
    assert!(frames > 0 && frames < CAMERA_FRAMES as u64, "{r}");
    let warnings = r["warnings"].to_string();
    assert!(
        warnings.contains("cut.mkv") && warnings.contains(&format!("decoded {frames} of the 20")),
        "{r}"
    );
    // An image sequence with a broken frame: left out, by name, the rest composited.
    let broken = d.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    for k in 0..4 {
        std::fs::copy(
            d.join(format!("camera/f{k}.png")),
            broken.join(format!("f{k}.png")),
        )
        .unwrap();
    }
    std::fs::write(broken.join("f2.png"), b"\x89PNG but not really").unwrap();
    run("{ kind = \"images\", path = \"broken\", pace = \"fast\" }").success();
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run.json")).unwrap()).unwrap();
    assert_eq!(r["frames_out"], 3, "{r}");
    assert!(r["warnings"].to_string().contains("f2.png"), "{r}");
}
