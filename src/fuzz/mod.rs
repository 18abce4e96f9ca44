//! A deterministic mutation fuzzer for every input relight parses: bundles, recordings, pipeline
//! files, OpenCV calibrations (YAML and JSON), probe calibrations (our TOML) and EXR environments.
//!
//! Case `k` of a [`Kind`] is a seed input ([`Seeds`]) mutated by [`mutate`] with a generator seeded
//! by `k`, driven through the library's public parser for that kind ([`Target::run`]). A case ends
//! [`Outcome::Ok`] (the input parsed) or [`Outcome::Error`] (a clean error, with its message);
//! anything else is a bug: a panic (caught here), an abort or a hang (seen by the supervisor of
//! `cargo bench --bench fuzz`, which runs cases in a child process).

pub mod mutate;
pub mod supervise;

use crate::bundle::Bundle;
use crate::calib::{DEMO_PROBE, load_probe, parse_probe};
use crate::config::Pipeline;
use crate::demo::{DEMO_ADAPTIVE_PIPELINE, DEMO_PIPELINE};
use crate::env::LatLongEnv;
use crate::pipeline::{
    CameraSource, Pace, ProbeImage, ProbeSource, Recorder, ReplayCamera, ReplayProbe, VideoFrame,
};
use mutate::Rng;
use std::path::{Path, PathBuf};

/// What is fuzzed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A baked bundle, through [`Bundle::open`].
    Bundle,
    /// A recording's camera or probe stream, replayed (looped, unpaced) for up to 64 frames.
    Recording,
    /// A pipeline file, through [`Pipeline::from_str`].
    Pipeline,
    /// An OpenCV `FileStorage` YAML calibration, through [`load_probe`].
    OpencvYaml,
    /// An OpenCV `FileStorage` JSON calibration, through [`load_probe`].
    OpencvJson,
    /// Our probe calibration TOML, through [`parse_probe`].
    ProbeToml,
    /// An EXR lat-long environment, through [`LatLongEnv::open`].
    Exr,
}

impl Kind {
    /// Every kind, in table order.
    pub const ALL: [Kind; 7] = [
        Kind::Bundle,
        Kind::Recording,
        Kind::Pipeline,
        Kind::OpencvYaml,
        Kind::OpencvJson,
        Kind::ProbeToml,
        Kind::Exr,
    ];

    /// Its name in tables and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Bundle => "bundle",
            Kind::Recording => "recording",
            Kind::Pipeline => "pipeline",
            Kind::OpencvYaml => "opencv-yaml",
            Kind::OpencvJson => "opencv-json",
            Kind::ProbeToml => "probe-toml",
            Kind::Exr => "exr",
        }
    }

    /// The kind called `name`.
    pub fn from_name(name: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// How one case ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// The input parsed.
    Ok,
    /// A clean error: the parser said what was wrong.
    Error(String),
    /// The parser panicked (a bug).
    Panic(String),
}

/// Seed inputs, one or more per kind, made once.
#[derive(Debug, Clone)]
pub struct Seeds {
    bundle: Vec<u8>,
    camera_stream: Vec<u8>,
    probe_stream: Vec<u8>,
    exr: Vec<u8>,
}

/// Errors making the seeds (a bake or a write that failed).
#[derive(Debug, thiserror::Error)]
#[error("fuzz seeds: {0}")]
pub struct SeedError(String);

fn seed_err(e: impl std::fmt::Display) -> SeedError {
    SeedError(e.to_string())
}

/// A tiny demo scene (80 × 60, 25 cells, one stratum): a real bundle of ≈ 150 kB that bakes in a
/// fraction of a second.
pub fn tiny_pipeline_text() -> String {
    crate::demo::small_demo_text()
        .replace("cells = 400", "cells = 25")
        .replace("width = 160", "width = 80")
        .replace("height = 120", "height = 60")
        .replace("fx = 135.0", "fx = 67.5")
        .replace("fy = 135.0", "fy = 67.5")
        .replace("cx = 80.375", "cx = 40.19")
        .replace("cy = 59.75", "cy = 29.9")
        .replace("strata = 4", "strata = 1")
}

impl Seeds {
    /// Bake the tiny bundle, record a short stream and write a small EXR, in `dir`.
    ///
    /// # Errors
    /// [`SeedError`] if any of them fails.
    pub fn new(dir: &Path) -> Result<Self, SeedError> {
        let p =
            Pipeline::from_str(&tiny_pipeline_text(), Path::new("tiny.toml")).map_err(seed_err)?;
        let frames = crate::bake::bake(&p.camera, &p.scene, &p.dome, &p.file.bake, &|_| {})
            .map_err(seed_err)?;
        let bundle_path = dir.join("seed.bundle");
        crate::bundle::write_bundle(
            &bundle_path,
            &frames,
            &p.dome,
            &p.file.bake,
            serde_json::Value::Null,
            1,
        )
        .map_err(seed_err)?;
        let rec = dir.join("seed-rec");
        let mut r = Recorder::create(&rec, (8, 6), (4, 4)).map_err(seed_err)?;
        for k in 0..3u64 {
            let mut f = VideoFrame::new(8, 6);
            f.timestamp_ns = k * 33_000_000;
            f.data
                .iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = (i as u64 * 7 + k) as u8);
            r.camera(&f).map_err(seed_err)?;
        }
        for k in 0..2u64 {
            let mut img = ProbeImage::new(4, 4);
            img.timestamp_ns = k * 100_000_000;
            r.probe(&img).map_err(seed_err)?;
        }
        drop(r);
        let exr_path = dir.join("seed.exr");
        exr::prelude::write_rgba_file(&exr_path, 16, 8, |x, y| {
            let v = (x + 16 * y) as f32 / 128.0;
            (v, 0.5 * v, 0.25, 1.0)
        })
        .map_err(seed_err)?;
        Self::new_from_files(dir)
    }

    /// The seeds [`Seeds::new`] wrote in `dir`.
    ///
    /// # Errors
    /// [`SeedError`] if one is missing.
    pub fn new_from_files(dir: &Path) -> Result<Self, SeedError> {
        let read =
            |p: &Path| std::fs::read(p).map_err(|e| seed_err(format!("{}: {e}", p.display())));
        Ok(Self {
            bundle: read(&dir.join("seed.bundle"))?,
            camera_stream: read(&dir.join("seed-rec/camera.rlr"))?,
            probe_stream: read(&dir.join("seed-rec/probe.rlr"))?,
            exr: read(&dir.join("seed.exr"))?,
        })
    }
}

/// Text seeds of the text kinds.
/// OpenCV fisheye calibrations as OpenCV's own `FileStorage` wrote them (`load_probe` reads a bare
/// OpenCV file as a Kannala–Brandt probe, so a pinhole seed would only ever fail).
const OPENCV_YAML: &str = include_str!("../../tests/data/opencv/fisheye.yml");
const OPENCV_JSON: &str = include_str!("../../tests/data/opencv/fisheye.json");
/// The `[run]` of the third pipeline seed: replay sources, more keys to mutate.
const REPLAY_RUN: &str = "[run]\npolicy = \"lossless\"\nring = 4\nday_period_s = 20.0\ncamera = { kind = \"replay\", path = \"rec\", loop = true }\nprobe = { kind = \"v4l2\", device = \"/dev/null\", width = 512, height = 512, fps = 10.0 }\nsink = { kind = \"png\", dir = \"out\" }\n";

/// Runs cases of one kind in a scratch directory of its own.
pub struct Target<'a> {
    kind: Kind,
    seeds: &'a Seeds,
    dir: PathBuf,
}

impl<'a> Target<'a> {
    /// A target writing its inputs under `dir` (created if missing).
    ///
    /// # Errors
    /// If `dir` cannot be created.
    pub fn new(kind: Kind, seeds: &'a Seeds, dir: &Path) -> std::io::Result<Self> {
        let dir = dir.join(kind.name());
        std::fs::create_dir_all(dir.join("rec"))?;
        Ok(Self { kind, seeds, dir })
    }

    /// The input of case `case`.
    pub fn input(&self, case: u64) -> Vec<u8> {
        let mut rng = Rng::new(self.kind as u64 + 1, case);
        let s = self.seeds;
        match self.kind {
            Kind::Bundle => {
                let mut b = mutate::bytes(&s.bundle, &mut rng);
                // Half the cases get valid checksums again, so the mutation reaches the checks
                // behind them (a CRC-valid file with wrong contents: a buggy writer, a hand edit).
                if rng.below(2) == 0 {
                    fix_bundle_checksums(&mut b);
                }
                b
            }
            Kind::Recording => {
                let seed = if rng.below(2) == 0 {
                    &s.camera_stream
                } else {
                    &s.probe_stream
                };
                mutate::bytes(seed, &mut rng)
            }
            Kind::Pipeline => {
                let base = match rng.below(3) {
                    0 => DEMO_PIPELINE.to_string(),
                    1 => DEMO_ADAPTIVE_PIPELINE.to_string(),
                    _ => {
                        let t = tiny_pipeline_text();
                        let run = t.find("[run]").unwrap_or(t.len());
                        format!("{}{REPLAY_RUN}", &t[..run])
                    }
                };
                mutate::text(&base, &mut rng)
            }
            Kind::OpencvYaml => mutate::text(OPENCV_YAML, &mut rng),
            Kind::OpencvJson => mutate::text(OPENCV_JSON, &mut rng),
            Kind::ProbeToml => mutate::text(DEMO_PROBE, &mut rng),
            Kind::Exr => mutate::bytes(&s.exr, &mut rng),
        }
    }

    /// Run case `case`: its input through the kind's parser, a panic caught and reported.
    pub fn run(&self, case: u64) -> Outcome {
        let input = self.input(case);
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.parse(&input))) {
            Ok(Ok(())) => Outcome::Ok,
            Ok(Err(e)) => Outcome::Error(e),
            Err(p) => Outcome::Panic(
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_default(),
            ),
        }
    }

    fn write(&self, name: &str, bytes: &[u8]) -> Result<PathBuf, String> {
        let p = self.dir.join(name);
        std::fs::write(&p, bytes).map_err(|e| format!("fuzz scratch {}: {e}", p.display()))?;
        Ok(p)
    }

    fn parse(&self, input: &[u8]) -> Result<(), String> {
        let text = || std::str::from_utf8(input).map_err(|e| format!("not UTF-8: {e}"));
        match self.kind {
            Kind::Bundle => {
                let p = self.write("case.bundle", input)?;
                Bundle::open(&p).map(|_| ()).map_err(|e| e.to_string())
            }
            Kind::Recording => {
                // Whichever stream the input is, replay it as both (a camera stream is RGB8, which
                // the probe replay reads too; a probe stream is refused as a camera).
                self.write("rec/camera.rlr", input)?;
                self.write("rec/probe.rlr", input)?;
                let rec = self.dir.join("rec");
                let probe = replay_probe(&rec);
                let camera = replay_camera(&rec);
                probe.and(camera)
            }
            Kind::Pipeline => {
                let path = self.dir.join("case.toml");
                Pipeline::from_str(text()?, &path)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }
            Kind::OpencvYaml => {
                let p = self.write("case.yml", input)?;
                load_probe(&p).map(|_| ()).map_err(|e| e.to_string())
            }
            Kind::OpencvJson => {
                let p = self.write("case.json", input)?;
                load_probe(&p).map(|_| ()).map_err(|e| e.to_string())
            }
            Kind::ProbeToml => parse_probe(text()?, &self.dir.join("case-probe.toml"))
                .map(|_| ())
                .map_err(|e| e.to_string()),
            Kind::Exr => {
                let p = self.write("case.exr", input)?;
                LatLongEnv::open(&p).map(|_| ()).map_err(|e| e.to_string())
            }
        }
    }
}

/// Recompute a bundle's payload and header checksums (payload CRC at byte 96, header CRC of bytes
/// `0..100` at byte 100; `docs/bundle.md`).
pub fn fix_bundle_checksums(b: &mut [u8]) {
    use crate::bundle::{HEADER_BYTES, HEADER_CRC_END};
    if b.len() < HEADER_BYTES {
        return;
    }
    let payload = crc32fast::hash(&b[HEADER_BYTES..]);
    b[96..100].copy_from_slice(&payload.to_le_bytes());
    let header = crc32fast::hash(&b[..HEADER_CRC_END]);
    b[HEADER_CRC_END..HEADER_CRC_END + 4].copy_from_slice(&header.to_le_bytes());
}

/// Frames a replay is pulled for: enough to loop a seed stream many times.
const REPLAY_FRAMES: usize = 64;

fn replay_camera(dir: &Path) -> Result<(), String> {
    let mut cam = ReplayCamera::open(dir, Pace::Fast, true).map_err(|e| e.to_string())?;
    let (w, h) = cam.size();
    let mut f = VideoFrame::new(w, h);
    for _ in 0..REPLAY_FRAMES {
        if !cam.next(&mut f).map_err(|e| e.to_string())? {
            break;
        }
    }
    Ok(())
}

fn replay_probe(dir: &Path) -> Result<(), String> {
    let mut probe = ReplayProbe::open(dir, Pace::Fast, true).map_err(|e| e.to_string())?;
    let (w, h) = probe.size();
    let mut img = ProbeImage::new(w, h);
    let mut last = None;
    for _ in 0..REPLAY_FRAMES {
        if !probe.next(&mut img).map_err(|e| e.to_string())? {
            break;
        }
        // A looped stream's time only moves forward: the lossless policy depends on it.
        if last.is_some_and(|t| img.timestamp_ns <= t) {
            return Err(format!(
                "looped replay went from {:?} to {} ns",
                last, img.timestamp_ns
            ));
        }
        last = Some(img.timestamp_ns);
    }
    Ok(())
}

/// Counts of outcomes for one kind.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Tally {
    /// Cases run.
    pub cases: u64,
    /// Parsed.
    pub ok: u64,
    /// Clean errors.
    pub errors: u64,
    /// Panics.
    pub panics: u64,
    /// Aborts (the process died: seen only by a supervisor).
    pub aborts: u64,
    /// Cases that ran past the time limit (seen only by a supervisor).
    pub timeouts: u64,
    /// The first few cases that were bugs, with what happened.
    pub bugs: Vec<(u64, String)>,
}

impl Tally {
    /// Count `outcome` of case `case`.
    pub fn add(&mut self, case: u64, outcome: &Outcome) {
        self.cases += 1;
        match outcome {
            Outcome::Ok => self.ok += 1,
            Outcome::Error(_) => self.errors += 1,
            Outcome::Panic(m) => {
                self.panics += 1;
                self.bug(case, format!("panic: {m}"));
            }
        }
    }

    /// Record a bug (kept for the first ten).
    pub fn bug(&mut self, case: u64, what: String) {
        if self.bugs.len() < 10 {
            self.bugs.push((case, what));
        }
    }
}
