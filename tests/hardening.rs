//! Every reproducer of issue 9 (hardening), kept: each bad input is a clean error that names the
//! file or flag and the bound, or a run that ends with a warning — never a panic, an abort, an
//! unbounded read or a hang.

mod common;

use common::{Edit, Fixture};

use assert_cmd::Command;
use common::stream::{method, record, setup};
use relight::bundle::Bundle;
use relight::config::Pipeline;
use relight::fuzz::{Kind, Outcome, Seeds, Target, fix_bundle_checksums};
use relight::pipeline::{
    CameraSource, Limits, Pace, PipelineError, Policy, ProbeImage, ProbeSource, ReplayCamera,
    ReplayProbe, Sink, SourceError, StreamReader, VideoFrame, run,
};
use std::path::Path;

fn relight() -> Command {
    Command::cargo_bin("relight").expect("binary")
}

/// The small demo with `[run] key = value` set (or added), the value written as TOML.
fn with_run(line: &str) -> String {
    run_fixture(line).text()
}

fn run_fixture(line: &str) -> Fixture {
    let (key, value) = line.split_once('=').expect("key = value");
    let path = format!("run.{}", key.trim());
    let f = Fixture::small_demo();
    if relight::demo::small_demo().get(&path).is_some() {
        f.set_toml(&path, value.trim())
    } else {
        f.add_toml(&path, value.trim())
    }
}

fn load_err(text: &str) -> String {
    Pipeline::from_str(text, Path::new("bad.toml"))
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn ring_is_bounded() {
    for v in ["9223372036854775807", "4294967296", "1000", "0"] {
        let e = load_err(&with_run(&format!("ring = {v}")));
        assert!(
            e.contains("bad.toml") && e.contains("ring") && e.contains("1..=64"),
            "{v}: {e}"
        );
    }
    // A float is a type error, with the line it is on.
    let e = load_err(&with_run("ring = 1e9"));
    assert!(
        e.contains("bad.toml") && e.contains("ring") && e.contains("line"),
        "{e}"
    );
}

#[test]
fn temporal_reuse_settings_are_checked() {
    // Parsed, defaults filled in.
    let p = Pipeline::from_str(
        &with_run("temporal = { max-error = 0.002 }"),
        Path::new("ok.toml"),
    )
    .unwrap();
    let t = p.file.run.temporal.expect("temporal");
    assert_eq!((t.max_error, t.refresh_every), (0.002, 256));
    for (v, key) in [
        ("{ max-error = -0.1 }", "max-error = -0.1"),
        ("{ max-error = 1.0 }", "max-error = 1"),
        ("{ max-error = nan }", "max-error = NaN"),
        ("{ refresh-every = 0 }", "refresh-every = 0"),
    ] {
        let e = load_err(&with_run(&format!("temporal = {v}")));
        assert!(e.contains("bad.toml") && e.contains(key), "{v}: {e}");
    }
    let e = load_err(&with_run("temporal = { max-error = 1e-3, every = 3 }"));
    assert!(e.contains("unknown field") && e.contains("every"), "{e}");
    let e = load_err(
        &run_fixture("temporal = {}")
            .add("run.ambient_fill", true)
            .text(),
    );
    assert!(e.contains("do not combine"), "{e}");
}

#[test]
fn synthetic_fps_is_bounded() {
    for v in ["0.0", "-30.0", "nan", "1e-300", "inf"] {
        for (src, default) in [("camera", "30.0"), ("probe", "10.0")] {
            let key = format!("run.{src}.fps");
            let demo = Fixture::small_demo();
            assert_eq!(
                relight::demo::small_demo().get(&key),
                Some(&relight::config::edit::value(default))
            );
            let e = load_err(&demo.set_toml(&key, v).text());
            assert!(
                e.contains(&format!("[run.{src}] fps")) && e.contains("0.1..=10000"),
                "{src} {v}: {e}"
            );
        }
    }
}

#[test]
fn day_period_is_bounded() {
    for v in ["0.0", "-1.0", "nan", "1e30"] {
        let e = load_err(&with_run(&format!("day_period_s = {v}")));
        assert!(e.contains("day_period_s"), "{v}: {e}");
    }
}

#[test]
fn durations_are_bounded_on_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::write(dir.path(), "p.toml", &common::small_demo_text());
    for v in ["nan", "inf", "1e30", "-1", "0"] {
        for cmd in [vec!["run"], vec!["record", "-o", "rec"]] {
            let mut args: Vec<&str> = cmd.clone();
            args.push(p.to_str().unwrap());
            args.extend(["--duration", v]);
            let out = relight()
                .current_dir(dir.path())
                .args(&args)
                .assert()
                .failure();
            let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
            assert!(
                err.contains("--duration") && err.contains("1e7"),
                "{args:?}: {err}"
            );
        }
    }
}

#[test]
fn dome_cells_are_bounded_before_anything_is_built() {
    let t0 = std::time::Instant::now();
    for v in ["4294967295", "1048577", "131073"] {
        let e = load_err(&Fixture::small_demo().set_toml("dome.cells", v).text());
        assert!(e.contains("cells") && e.contains("131072"), "{v}: {e}");
    }
    let e = load_err(&Fixture::small_demo().add("bake.fine_split", 64).text());
    assert!(e.contains("fine_split"), "{e}");
    // The library refuses too (a bundle's metadata goes through it).
    let spec = relight::dome::DomeSpec {
        cells: 1_048_577,
        ..Default::default()
    };
    assert!(relight::dome::Dome::new(spec).is_err());
    assert!(relight::dome::NestedDome::new(relight::dome::DomeSpec::default(), 64).is_err());
    // Checked, not built: 1048577 cells took > 120 s to build. (Not a speed test: a build of the
    // refused dome would take minutes, so this bound can only fail if the check moved behind it.)
    assert!(t0.elapsed().as_secs() < 60, "{:?}", t0.elapsed());
}

fn seeds() -> (tempfile::TempDir, Seeds) {
    let dir = tempfile::tempdir().unwrap();
    let s = Seeds::new(dir.path()).unwrap();
    (dir, s)
}

#[test]
fn bundle_metadata_that_disagrees_with_the_header_is_refused_before_its_dome_is_built() {
    let (dir, _) = seeds();
    let mut b = std::fs::read(dir.path().join("seed.bundle")).unwrap();
    let at = b
        .windows(10)
        .position(|w| w == b"\"cells\":25")
        .expect("dome cells in the metadata");
    b[at + 8..at + 10].copy_from_slice(b"99");
    fix_bundle_checksums(&mut b);
    let p = dir.path().join("meta.bundle");
    std::fs::write(&p, &b).unwrap();
    let e = Bundle::open(&p).unwrap_err().to_string();
    assert!(
        e.contains("meta.bundle") && e.contains("metadata describes 99"),
        "{e}"
    );
}

#[test]
fn non_finite_and_negative_bundle_values_are_refused() {
    let (dir, _) = seeds();
    let good = std::fs::read(dir.path().join("seed.bundle")).unwrap();
    let bundle = Bundle::open(&dir.path().join("seed.bundle")).unwrap();
    // The first dense value of the object set (T°, never negative): NaN, +Inf, then −1 (f16 bits).
    let start = bundle.header().layout(
        bundle.region().object.tiles.len(),
        bundle.region().influence.tiles.len(),
    );
    let at = start.values[0].start;
    for (bits, what) in [(0x7e00u16, "NaN"), (0x7c00, "inf"), (0xbc00, "-")] {
        let mut b = good.clone();
        b[at..at + 2].copy_from_slice(&bits.to_le_bytes());
        fix_bundle_checksums(&mut b);
        let p = dir.path().join("nan.bundle");
        std::fs::write(&p, &b).unwrap();
        let e = Bundle::open(&p).unwrap_err().to_string();
        assert!(e.contains("nan.bundle") && e.contains(what), "{what}: {e}");
    }
    // Albedo: f32 NaN.
    let mut b = good.clone();
    let a = start.albedo.start;
    b[a..a + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    fix_bundle_checksums(&mut b);
    let p = dir.path().join("albedo.bundle");
    std::fs::write(&p, &b).unwrap();
    let e = Bundle::open(&p).unwrap_err().to_string();
    assert!(e.contains("albedo"), "{e}");
}

#[test]
fn meta_longer_than_the_payload_says_so_instead_of_equal_numbers() {
    let (dir, _) = seeds();
    let mut b = std::fs::read(dir.path().join("seed.bundle")).unwrap();
    let len = b.len() as u64;
    // meta_len is the u64 at byte 56 (`docs/bundle.md`).
    b[56..64].copy_from_slice(&(len + 1).to_le_bytes());
    fix_bundle_checksums(&mut b);
    let p = dir.path().join("meta.bundle");
    std::fs::write(&p, &b).unwrap();
    let e = Bundle::open(&p).unwrap_err().to_string();
    assert!(
        !e.contains(&format!("is {len} bytes, its header describes {len}")),
        "{e}"
    );
    assert!(e.contains("meta.bundle"), "{e}");
}

#[test]
fn an_exr_data_window_of_2_28_rows_is_refused_before_allocation() {
    let (dir, s) = seeds();
    let mut b = std::fs::read(dir.path().join("seed.exr")).unwrap();
    let name = b"dataWindow\0box2i\0";
    let at = b.windows(name.len()).position(|w| w == name).unwrap() + name.len() + 4;
    // box2i: xMin, yMin, xMax, yMax (i32).
    b[at + 12..at + 16].copy_from_slice(&(1i32 << 28).to_le_bytes());
    let p = dir.path().join("tall.exr");
    std::fs::write(&p, &b).unwrap();
    let e = relight::env::LatLongEnv::open(&p).unwrap_err().to_string();
    assert!(e.contains("tall.exr") && e.contains("data window"), "{e}");
    // The two fuzz cases that aborted (206 GB allocations) before the check existed.
    let t = Target::new(Kind::Exr, &s, dir.path()).unwrap();
    for case in [1285, 11167] {
        assert!(matches!(t.run(case), Outcome::Error(_)), "exr case {case}");
    }
}

#[test]
fn huge_probe_calibrations_are_refused_before_the_sampler() {
    let text = Fixture::parse(relight::calib::DEMO_PROBE)
        .set("lens.width", 100000)
        .set("lens.height", 100000)
        .text();
    let e = relight::calib::parse_probe(&text, Path::new("big-probe.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("big-probe.toml") && e.contains("16384"), "{e}");
}

#[test]
fn devices_are_not_read_as_files() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("zero.toml");
    std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
    let e = load_err(&format!(
        "extends = \"/dev/zero\"\n{}",
        common::small_demo_text()
    ));
    assert!(
        e.contains("/dev/zero") && e.contains("not a regular file"),
        "{e}"
    );
    for p in [Path::new("/dev/zero"), link.as_path()] {
        let e = relight::calib::load_probe(p).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{}: {e}", p.display());
    }
    let e = Pipeline::load(&link).unwrap_err().to_string();
    assert!(
        e.contains("zero.toml") && e.contains("not a regular file"),
        "{e}"
    );
}

/// A recording stream file: header, then `(timestamp, bytes)` records.
fn stream(width: u32, height: u32, records: &[(u64, usize)]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"RLRECRD1");
    b.extend_from_slice(&1u32.to_le_bytes());
    b.extend_from_slice(&width.to_le_bytes());
    b.extend_from_slice(&height.to_le_bytes());
    b.extend_from_slice(&[0; 12]);
    for &(ts, n) in records {
        b.extend_from_slice(&ts.to_le_bytes());
        b.extend_from_slice(&(n as u64).to_le_bytes());
        b.extend(std::iter::repeat_n(7u8, n));
    }
    b
}

#[test]
fn recording_headers_and_records_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("camera.rlr");
    // 2^28 pixels in the header.
    std::fs::write(&p, stream(1 << 14, 1 << 14, &[])).unwrap();
    let e = StreamReader::open(&p).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("camera.rlr") && e.contains("16384x16384"), "{e}");
    // A valid 4096x4096 header whose record claims a whole frame the file does not have: no
    // 50 MB frame is allocated, the stream is truncated.
    let mut b = stream(4096, 4096, &[]);
    b.extend_from_slice(&0u64.to_le_bytes());
    b.extend_from_slice(&(3u64 * 4096 * 4096).to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    let mut r = StreamReader::open(&p).unwrap();
    let mut buf = Vec::new();
    assert_eq!(r.next(&mut buf).unwrap(), None);
    assert!(r.truncated && buf.capacity() == 0, "{}", buf.capacity());
}

#[test]
fn timestamps_must_not_go_back_or_jump() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("camera.rlr");
    for (records, want) in [
        (vec![(0, 12), (10, 12), (5, 12)], "go back"),
        (vec![(0, 12), (u64::MAX / 2, 12)], "60 s allowed"),
    ] {
        std::fs::write(&p, stream(2, 2, &records)).unwrap();
        let mut cam = ReplayCamera::open(dir.path(), Pace::Timestamps, false).unwrap();
        let mut f = VideoFrame::new(2, 2);
        let t0 = std::time::Instant::now();
        let e = loop {
            match cam.next(&mut f) {
                Ok(true) => continue,
                Ok(false) => panic!("{want}: the stream ended without an error"),
                Err(e) => break e.to_string(),
            }
        };
        assert!(e.contains("camera.rlr") && e.contains(want), "{e}");
        // Not a speed test: without the bound this sleeps for 292 years.
        assert!(t0.elapsed().as_secs() < 30);
    }
}

#[test]
fn a_looped_one_frame_stream_moves_time_forward() {
    let dir = tempfile::tempdir().unwrap();
    // One probe frame (RGB8 4x4), and a stream of equal timestamps.
    for records in [vec![(5, 48)], vec![(5, 48), (5, 48), (5, 48)]] {
        std::fs::write(dir.path().join("probe.rlr"), stream(4, 4, &records)).unwrap();
        let mut probe = ReplayProbe::open(dir.path(), Pace::Fast, true).unwrap();
        let mut img = ProbeImage::new(4, 4);
        let mut last = None;
        for _ in 0..3000 {
            assert!(probe.next(&mut img).unwrap());
            assert!(last.is_none_or(|l| img.timestamp_ns >= l));
            last = Some(img.timestamp_ns);
        }
        // At least 1 ms per frame per loop: a lossless run reaches a camera time of 1 s within
        // 1000 loops (it took 10^9 at 1 ns a loop).
        assert!(last.unwrap() >= 999_000_000, "{last:?}");
    }
}

#[test]
fn lossless_loop_over_a_one_frame_probe_completes() {
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 9);
    // Keep only the first probe record.
    let probe = dir.path().join("probe.rlr");
    let b = std::fs::read(&probe).unwrap();
    let (w, h) = s.day.probe_size;
    let one = 32 + 16 + 12 * w as usize * h as usize;
    std::fs::write(&probe, &b[..one]).unwrap();
    let report = run(
        &method(&s),
        Box::new(ReplayCamera::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(ReplayProbe::open(dir.path(), Pace::Fast, true).unwrap()),
        Box::new(relight::pipeline::NullSink),
        Policy::Lossless,
        Limits::default(),
        2,
    )
    .unwrap();
    assert_eq!(report.frames_out, 9);
}

/// A probe that never yields a frame.
struct NoProbe;
impl ProbeSource for NoProbe {
    fn size(&self) -> (u32, u32) {
        (4, 4)
    }
    fn next(&mut self, _: &mut ProbeImage) -> Result<bool, SourceError> {
        Ok(false)
    }
}

#[test]
fn no_lighting_is_a_warning_not_a_stall() {
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 6);
    let t0 = std::time::Instant::now();
    let report = run(
        &method(&s),
        Box::new(ReplayCamera::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(NoProbe),
        Box::new(relight::pipeline::NullSink),
        Policy::Live,
        Limits::default(),
        2,
    )
    .unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("no lighting received")),
        "{:?}",
        report.warnings
    );
    // The 30 s first-lighting wait must end with the probe stream (not a speed bound).
    assert!(t0.elapsed().as_secs() < 20, "{:?}", t0.elapsed());
}

#[test]
fn a_truncated_recording_is_a_warning() {
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 6);
    let cam = dir.path().join("camera.rlr");
    let b = std::fs::read(&cam).unwrap();
    std::fs::write(&cam, &b[..b.len() - 100]).unwrap();
    let report = run(
        &method(&s),
        Box::new(ReplayCamera::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(ReplayProbe::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(relight::pipeline::NullSink),
        Policy::Lossless,
        Limits::default(),
        2,
    )
    .unwrap();
    assert_eq!(report.frames_out, 5);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("camera.rlr") && w.contains("partial record")),
        "{:?}",
        report.warnings
    );
}

/// A sink that panics on its third frame.
struct Panicky(u32);
impl Sink for Panicky {
    fn write(&mut self, _: &VideoFrame) -> Result<(), SourceError> {
        self.0 += 1;
        assert!(self.0 < 3, "sink bug");
        Ok(())
    }
}

/// A camera that panics on its second frame.
struct PanickyCamera(u32, (u32, u32));
impl CameraSource for PanickyCamera {
    fn size(&self) -> (u32, u32) {
        self.1
    }
    fn next(&mut self, f: &mut VideoFrame) -> Result<bool, SourceError> {
        self.0 += 1;
        assert!(self.0 < 2, "camera bug");
        f.timestamp_ns = 0;
        Ok(true)
    }
}

#[test]
fn a_stage_panic_is_an_error_naming_the_stage() {
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 6);
    // Lossless, so that the sink surely sees its third frame.
    let r = run(
        &method(&s),
        Box::new(ReplayCamera::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(ReplayProbe::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(Panicky(0)),
        Policy::Lossless,
        Limits::default(),
        2,
    );
    match r {
        Err(PipelineError::StagePanic { stage, message }) => {
            assert_eq!(stage, "sink");
            assert!(message.contains("sink bug"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    for policy in [Policy::Live, Policy::Lossless] {
        let size = s.pipeline.camera.size();
        let t0 = std::time::Instant::now();
        let r = run(
            &method(&s),
            Box::new(PanickyCamera(0, size)),
            Box::new(ReplayProbe::open(dir.path(), Pace::Fast, false).unwrap()),
            Box::new(relight::pipeline::NullSink),
            policy,
            Limits::default(),
            2,
        );
        assert!(
            matches!(
                &r,
                Err(PipelineError::StagePanic {
                    stage: "camera source",
                    ..
                })
            ),
            "{policy:?}: {r:?}"
        );
        // No 30 s stall behind the panic (not a speed bound).
        assert!(t0.elapsed().as_secs() < 20, "{:?}", t0.elapsed());
    }
}

#[test]
fn the_cache_key_follows_the_calibration_values_not_the_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let yml = std::fs::read_to_string("calib/examples/camera-opencv.yml").unwrap();
    std::fs::write(dir.path().join("cam.yml"), &yml).unwrap();
    // The small demo's lens, read from an OpenCV file instead.
    let text = common::small_demo_text();
    let start = text.find("[camera.lens]").unwrap();
    let end = text.find("[camera.pose]").unwrap();
    let text = format!(
        "{}[camera.lens]\nmodel = \"pinhole\"\nopencv = \"cam.yml\"\n\n{}",
        &text[..start],
        &text[end..]
    );
    let p = dir.path().join("p.toml");
    std::fs::write(&p, &text).unwrap();
    let before = Pipeline::load(&p).unwrap().scene_hash();
    std::fs::write(
        dir.path().join("cam.yml"),
        yml.edit("5.4e+02, 0., 3.21e+02", "5.5e+02, 0., 3.21e+02"),
    )
    .unwrap();
    let after = Pipeline::load(&p).unwrap().scene_hash();
    assert_ne!(before, after, "an edited calibration must rebake");
}

#[test]
fn errors_say_each_cause_once_and_name_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = relight()
        .current_dir(dir.path())
        .args(["run", "missing.toml"])
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(err.contains("missing.toml"), "{err}");
    let e = load_err(&with_run("ring = \"two\""));
    assert!(e.contains("line") && e.contains("ring"), "{e}");
}

#[test]
fn day_keyframes_are_bounded() {
    for v in ["0", "1", "257", "100000000"] {
        let e = load_err(&with_run(&format!("day_keyframes = {v}")));
        assert!(
            e.contains("[run] day_keyframes") && e.contains("2..=256"),
            "{v}: {e}"
        );
    }
}
