//! The streaming pipeline: replay determinism, record → replay round trips, bounded latency under a
//! slow sink, no allocation per camera frame, and the V4L2 source without a camera.

mod common;

use common::stream::{Setup, method, record, setup};

use relight::eval::synthetic::{SyntheticCamera, SyntheticProbe};
use relight::pipeline::{
    CameraSource, Limits, Pace, Policy, ProbeImage, ProbeSource, ReplayCamera, ReplayProbe, Sink,
    SourceError, StreamReader, VideoFrame, run,
};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The tests of this binary run one at a time: several measure a live run's timing, and a bake in
/// a test beside them (on the shared rayon pool) would starve their lighting stage for seconds.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// FNV-1a of `bytes`.
fn fnv_hash(bytes: &[u8]) -> u64 {
    use std::hash::Hasher;
    let mut h = fnv::FnvHasher::default();
    h.write(bytes);
    h.finish()
}

/// Keeps a hash of every frame it is given.
#[derive(Clone, Default)]
struct Collect(Arc<Mutex<Vec<(u64, u64, u64)>>>);
impl Sink for Collect {
    fn write(&mut self, f: &VideoFrame) -> Result<(), SourceError> {
        let h = fnv_hash(&f.data);
        self.0.lock().unwrap().push((f.seq, f.timestamp_ns, h));
        Ok(())
    }
}

/// Sleeps on every frame.
struct Slow(Duration);
impl Sink for Slow {
    fn write(&mut self, _: &VideoFrame) -> Result<(), SourceError> {
        std::thread::sleep(self.0);
        Ok(())
    }
}

fn replay(s: &Setup, dir: &Path, sink: Box<dyn Sink>) -> relight::pipeline::RunReport {
    run(
        &method(s),
        Box::new(ReplayCamera::open(dir, Pace::Fast, false).unwrap()),
        Box::new(ReplayProbe::open(dir, Pace::Fast, false).unwrap()),
        sink,
        Policy::Lossless,
        Limits::default(),
        2,
    )
    .unwrap()
}

/// A live run of `s`'s method for `secs` seconds: the synthetic camera at 60 fps, `probe`, `sink`.
fn live_run(
    s: &Setup,
    probe: Box<dyn ProbeSource>,
    sink: Box<dyn Sink>,
    secs: u64,
) -> relight::pipeline::RunReport {
    run(
        &method(s),
        Box::new(SyntheticCamera::new(s.day.clone(), 60.0).unwrap()),
        probe,
        sink,
        Policy::Live,
        Limits {
            duration: Some(Duration::from_secs(secs)),
            frames: None,
            ..Default::default()
        },
        2,
    )
    .unwrap()
}

/// The synthetic probe of `s`'s day at `fps`.
fn probe_at(s: &Setup, fps: f64) -> Box<SyntheticProbe> {
    Box::new(SyntheticProbe::new(s.day.clone(), fps).unwrap())
}

#[test]
fn lossless_replay_is_deterministic_and_keeps_every_frame() {
    let _serial = serial();
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 30);
    let (a, b) = (Collect::default(), Collect::default());
    let ra = replay(&s, dir.path(), Box::new(a.clone()));
    let rb = replay(&s, dir.path(), Box::new(b.clone()));
    let (a, b) = (a.0.lock().unwrap().clone(), b.0.lock().unwrap().clone());
    assert_eq!(a.len(), 30);
    assert_eq!(ra.frames_out, 30);
    assert_eq!(ra.dropped, relight::pipeline::Dropped::default());
    assert_eq!(a, b, "two replays differ");
    assert_eq!(rb.lighting_updates, 10);
    assert!(a.windows(2).all(|w| w[0].0 < w[1].0), "frames out of order");
    // The object is there: composites differ from the recorded camera frames.
    let mut reader = StreamReader::open(&dir.path().join("camera.rlr")).unwrap();
    let mut buf = Vec::new();
    reader.next(&mut buf).unwrap();
    let h0 = fnv_hash(&buf);
    assert_ne!(h0, a[0].2);
}

#[test]
fn record_then_replay_round_trips_frames_and_timestamps() {
    let _serial = serial();
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 12);
    // The recording against a fresh render of the same frames.
    let mut cam = SyntheticCamera::new(s.day.clone(), 300.0).unwrap();
    let mut replay = ReplayCamera::open(dir.path(), Pace::Fast, false).unwrap();
    let (w, h) = cam.size();
    let (mut a, mut b) = (VideoFrame::new(w, h), VideoFrame::new(w, h));
    for _ in 0..12 {
        assert!(cam.next(&mut a).unwrap());
        assert!(replay.next(&mut b).unwrap());
        assert_eq!((a.timestamp_ns, &a.data), (b.timestamp_ns, &b.data));
    }
    assert!(
        !replay.next(&mut b).unwrap(),
        "the replay ends with the recording"
    );
    let mut probe = ReplayProbe::open(dir.path(), Pace::Fast, false).unwrap();
    let mut img = ProbeImage::new(probe.size().0, probe.size().1);
    let mut n = 0;
    while probe.next(&mut img).unwrap() {
        // Probe frames were made at 100 fps.
        assert_eq!(img.timestamp_ns, n as u64 * 10_000_000);
        n += 1;
    }
    assert_eq!(n, 4);
    // A recording cut mid-record (Ctrl-C, power loss) keeps every complete frame.
    let cam_file = dir.path().join("camera.rlr");
    let len = std::fs::metadata(&cam_file).unwrap().len();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&cam_file)
        .unwrap();
    f.set_len(len - 100).unwrap();
    let mut r = StreamReader::open(&cam_file).unwrap();
    let mut buf = Vec::new();
    let mut k = 0;
    while r.next(&mut buf).unwrap().is_some() {
        k += 1;
    }
    assert_eq!(k, 11);
    assert!(r.truncated);
    // Not a recording at all.
    std::fs::write(
        dir.path().join("junk.rlr"),
        b"hello there, not a recording at all",
    )
    .unwrap();
    let e = StreamReader::open(&dir.path().join("junk.rlr"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("junk.rlr"), "{e}");
}

#[test]
fn a_slow_sink_costs_frames_not_latency_or_memory() {
    let _serial = serial();
    let s = setup();
    let r = live_run(
        &s,
        probe_at(&s, 10.0),
        Box::new(Slow(Duration::from_millis(40))),
        2,
    );
    eprintln!("slow sink: {r:?}");
    assert!(r.frames_in >= 100, "{}", r.frames_in);
    assert!(
        r.frames_out < r.frames_in / 2,
        "the sink cannot keep up: {} of {}",
        r.frames_out,
        r.frames_in
    );
    let d = r.dropped;
    let dropped = d.camera_source + d.compositor + d.sink;
    assert!(dropped > 0, "drops are counted: {d:?}");
    // Every frame is written, dropped and counted, or was still in one of the bounded pools at the
    // stop (3 links of 2 + 3 buffers).
    let unaccounted = r.frames_in - r.frames_out - dropped;
    assert!(
        unaccounted <= 15,
        "{unaccounted} frames neither written nor counted as dropped"
    );
    // Latency stays bounded by the rings (a few 40 ms sink periods), not by the run's length: a queue
    // that grew would reach most of the 2 s run.
    assert!(r.latency_ms.max < 1000.0, "{:?}", r.latency_ms);
}

#[test]
fn v4l2_without_a_camera_names_the_device() {
    let _serial = serial();
    let e = match relight::io::open_v4l2(
        "/dev/video-relight-absent",
        relight::io::PixelFormat::Yuyv,
        640,
        480,
        30.0,
    ) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("opened a device that does not exist"),
    };
    assert!(e.contains("/dev/video-relight-absent"), "{e}");
}

#[test]
fn yuyv_and_mjpeg_convert_and_truncated_frames_are_errors() {
    let _serial = serial();
    use relight::io::{ConvertError, mjpeg_to_rgb, yuyv_to_rgb};
    // Two pixels: black and white with neutral chroma; then pure red-ish chroma.
    let yuyv = [16u8, 128, 235, 128, 81, 90, 81, 240];
    let mut out = Vec::new();
    yuyv_to_rgb(&yuyv, 4, 1, &mut out).unwrap();
    assert_eq!(&out[..6], &[0, 0, 0, 255, 255, 255]);
    assert!(
        out[6] > 200 && out[7] < 40 && out[8] < 40,
        "BT.601 red: {:?}",
        &out[6..9]
    );
    assert!(matches!(
        yuyv_to_rgb(&yuyv[..6], 4, 1, &mut out),
        Err(ConvertError::Size { .. })
    ));
    // A JPEG made here, decoded back close to its source.
    let (w, h) = (32u32, 16u32);
    let src: Vec<u8> = (0..w * h)
        .flat_map(|i| [(i % 32 * 8) as u8, 128, (i / 32 * 16) as u8])
        .collect();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
        .encode(&src, w, h, image::ExtendedColorType::Rgb8)
        .unwrap();
    mjpeg_to_rgb(&jpeg, w, h, &mut out).unwrap();
    let worst = out
        .iter()
        .zip(&src)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(worst < 24, "JPEG round trip off by {worst}");
    // Truncated: an error (the V4L2 source drops and counts it), never a panic.
    assert!(matches!(
        mjpeg_to_rgb(&jpeg[..jpeg.len() / 2], w, h, &mut out),
        Err(ConvertError::Jpeg(_))
    ));
    assert!(matches!(
        mjpeg_to_rgb(&jpeg, w + 1, h, &mut out),
        Err(ConvertError::Jpeg(_))
    ));
}

/// A probe source that takes `delay` per frame: lighting that updates slowly.
struct SlowProbe(SyntheticProbe, Duration);
impl ProbeSource for SlowProbe {
    fn size(&self) -> (u32, u32) {
        self.0.size()
    }
    fn next(&mut self, img: &mut ProbeImage) -> Result<bool, SourceError> {
        std::thread::sleep(self.1);
        self.0.next(img)
    }
}

#[test]
fn slow_lighting_never_holds_video_back() {
    let _serial = serial();
    let s = setup();
    let probe = SlowProbe(*probe_at(&s, 1000.0), Duration::from_millis(300));
    let r = live_run(
        &s,
        Box::new(probe),
        Box::new(relight::pipeline::NullSink),
        2,
    );
    eprintln!("slow lighting: {r:?}");
    // Video keeps its rate: only the frames before the first lighting (300 ms, 18 frames at 60 fps)
    // are dropped, plus a few at start-up. The bounds are set by the probe's 300 ms, not by this
    // machine's speed: a compositor that waited for lighting would lose ~ 0.3 s of every 0.3 s and
    // hold the median frame for ≥ 150 ms; the lighting used is at most about one probe period old.
    assert!(
        r.frames_out + 30 >= r.frames_in,
        "{} of {}",
        r.frames_out,
        r.frames_in
    );
    assert!(r.latency_ms.p50 < 150.0, "{:?}", r.latency_ms);
    assert!(r.lighting_age_ms.max < 1000.0, "{:?}", r.lighting_age_ms);
    assert!(
        r.lighting_updates >= 3 && r.lighting_updates <= 8,
        "{}",
        r.lighting_updates
    );
}

#[test]
fn a_nested_bundle_streams_through_its_cut() {
    let _serial = serial();
    use relight::light::{CutBudget, sampling_dome};
    let s = setup();
    let dir = tempfile::tempdir().unwrap();
    record(&s, dir.path(), 12);
    // The small demo with 100 coarse cells split 4x4, as pipelines/demo-adaptive.toml does at 8x8.
    let text = common::Fixture::small_demo()
        .set("dome.cells", 100)
        .set("bake.strata", 2)
        .add("bake.fine_split", 4)
        .text();
    let p = relight::config::Pipeline::from_str(&text, Path::new("tests/adaptive.toml")).unwrap();
    let bundles = tempfile::tempdir().unwrap();
    let nested = common::baked(&p, bundles.path(), "nested.bundle");
    let calib = relight::calib::parse_probe(
        relight::calib::DEMO_PROBE,
        Path::new("calib/demo-probe.toml"),
    )
    .unwrap();
    let sampler = relight::probe::ProbeSampler::new(&calib, sampling_dome(&nested));
    let energy = relight::prune::cell_energy(&nested);
    let variation = relight::cut::fine_variation(&nested);
    let plan = relight::composite::CompositePlan::new(&nested);
    let m = relight::pipeline::Method {
        model: relight::light::LightModel::Cut {
            budget: CutBudget::Frames(150),
            variation: &variation,
        },
        ..relight::pipeline::Method::plain(&nested, &sampler, &energy, &plan)
    };
    let out = Collect::default();
    let r = run(
        &m,
        Box::new(ReplayCamera::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(ReplayProbe::open(dir.path(), Pace::Fast, false).unwrap()),
        Box::new(out.clone()),
        Policy::Lossless,
        Limits::default(),
        2,
    )
    .unwrap();
    assert_eq!(r.frames_out, 12);
    assert_eq!(r.lighting_updates, 4);
    // Every update blends the 100 coarse frames plus 50 fine ones, and says what that costs.
    assert_eq!(r.kept_mean, 150.0);
    // The declared error it reports is the cut's own estimate, averaged over the 4 updates: the
    // same choice made by the plain functions on the recorded probe frames. The run sums it in
    // parts per billion (truncated), so the two agree to 1e-9 a frame.
    let (mut sum, mut n) = (0.0, 0);
    for (_, img) in common::stream::recorded_probe_frames(dir.path()) {
        sum += m.choose(&img).unwrap().1.report.dropped_energy_fraction;
        n += 1;
    }
    assert_eq!(n, 4);
    assert!(sum > 0.0, "the cut declares some error");
    assert!(
        (r.estimated_error_mean - sum / 4.0).abs() <= 4e-9,
        "{} vs {}",
        r.estimated_error_mean,
        sum / 4.0
    );
    // The composites are the cut's own, not the 400-cell blend's.
    let flat = Collect::default();
    replay(&s, dir.path(), Box::new(flat.clone()));
    let (a, b) = (
        out.0.lock().unwrap().clone(),
        flat.0.lock().unwrap().clone(),
    );
    assert_eq!(a.len(), b.len());
    assert_ne!(
        a[0].2, b[0].2,
        "the cut and the 400-cell blend give the same bytes"
    );
}

/// The nice values of this process's threads whose names start with `prefix` (`/proc`, Linux).
#[cfg(target_os = "linux")]
fn nice_of_threads(prefix: &str) -> Vec<i32> {
    let mut out = Vec::new();
    for task in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
        let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
        if !comm.starts_with(prefix) {
            continue;
        }
        let stat = std::fs::read_to_string(task.path().join("stat")).unwrap_or_default();
        // After the name's closing parenthesis: field 3 (state) on; the nice value is field 19.
        let after = &stat[stat.rfind(')').unwrap() + 1..];
        out.push(after.split_whitespace().nth(16).unwrap().parse().unwrap());
    }
    out
}

/// Per frame written: the lighting pool's threads' nice values, and the sink thread's own.
#[cfg(target_os = "linux")]
type NiceSeen = (Vec<i32>, i32);

/// Records a [`NiceSeen`] per frame written.
#[cfg(target_os = "linux")]
#[derive(Clone, Default)]
struct Priorities(Arc<Mutex<Vec<NiceSeen>>>);
#[cfg(target_os = "linux")]
impl Sink for Priorities {
    fn write(&mut self, _: &VideoFrame) -> Result<(), SourceError> {
        // (Thread names are cut to 15 bytes: `relight-lighting-0` reads `relight-lightin`.)
        let lighting = nice_of_threads("relight-lightin");
        let own = relight::pipeline::priority::this_thread_nice().unwrap();
        self.0.lock().unwrap().push((lighting, own));
        Ok(())
    }
}

/// Live, the lighting's updates run on threads `BACKGROUND_NICE` steps nicer than the stages
/// that carry frames (so a 4K update, several frame times long on two cores, cannot delay a
/// frame): seen from the sink's thread during a run, in `/proc`, as the scheduler sees them.
#[cfg(target_os = "linux")]
#[test]
fn the_lighting_runs_below_the_frames_priority() {
    use relight::pipeline::priority::BACKGROUND_NICE;
    let _serial = serial();
    let s = setup();
    let seen = Priorities::default();
    let r = live_run(&s, probe_at(&s, 10.0), Box::new(seen.clone()), 1);
    assert!(r.lighting_updates > 0, "{r:?}");
    let seen = seen.0.lock().unwrap();
    assert!(seen.len() > 10, "{} frames written", seen.len());
    // The pool lives while the lighting stage runs: not yet at the first frames' writes (the
    // camera starts once the first update is out, but the sink may see its first frame before
    // the scan), nor after the stage has ended at the run's stop.
    let during: Vec<_> = seen.iter().filter(|(l, _)| !l.is_empty()).collect();
    assert!(
        2 * during.len() > seen.len(),
        "the lighting pool seen in {} of {} frames",
        during.len(),
        seen.len()
    );
    let base = relight::pipeline::priority::this_thread_nice().unwrap();
    for (lighting, own) in during {
        assert_eq!(
            lighting.len(),
            rayon::current_num_threads(),
            "the lighting pool's threads: {lighting:?}"
        );
        for &n in lighting {
            assert_eq!(
                n,
                (own + BACKGROUND_NICE).min(19),
                "a lighting thread's nice value"
            );
        }
        // The frames' own threads keep the process's priority (the test's is the same process's).
        assert_eq!(*own, base, "the sink thread was lowered");
    }
}
