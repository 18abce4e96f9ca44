//! Shared setup of the streaming-pipeline tests: the small demo scene baked, its probe sampler, and
//! a short synthetic day.

use relight::bundle::Bundle;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::eval::synthetic::{SyntheticCamera, SyntheticDay, SyntheticProbe};
use relight::pipeline::{CameraSource, Method, ProbeImage, ProbeSource, Recorder, VideoFrame};
use relight::probe::ProbeSampler;
use relight::prune::cell_energy;
use std::path::Path;
use std::sync::Arc;

pub struct Setup {
    pub pipeline: Pipeline,
    pub bundle: Bundle,
    pub sampler: ProbeSampler,
    pub energy: Vec<f64>,
    pub plan: relight::composite::CompositePlan,
    pub day: Arc<SyntheticDay>,
    _dir: tempfile::TempDir,
}

pub fn setup() -> Setup {
    let pipeline = super::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let p = &pipeline;
    let bundle = super::baked(p, dir.path(), "b.bundle");
    let calib = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    let sampler = ProbeSampler::new(&calib, &p.dome);
    let energy = cell_energy(&bundle);
    let plan = relight::composite::CompositePlan::new(&bundle);
    let day = Arc::new(
        SyntheticDay::new(&p.camera, &p.scene, p.dome.spec().domain, &calib, 4, 2.0).unwrap(),
    );
    Setup {
        pipeline,
        bundle,
        sampler,
        energy,
        plan,
        day,
        _dir: dir,
    }
}

pub fn record(s: &Setup, dir: &Path, frames: u64) {
    let mut cam = SyntheticCamera::new(s.day.clone(), 300.0).unwrap();
    let mut probe = SyntheticProbe::new(s.day.clone(), 100.0).unwrap();
    let mut rec = Recorder::create(dir, cam.size(), probe.size()).unwrap();
    let (w, h) = cam.size();
    let mut f = VideoFrame::new(w, h);
    let mut img = ProbeImage::new(probe.size().0, probe.size().1);
    for k in 0..frames {
        assert!(cam.next(&mut f).unwrap());
        rec.camera(&f).unwrap();
        if k % 3 == 0 {
            assert!(probe.next(&mut img).unwrap());
            rec.probe(&img).unwrap();
        }
    }
}

pub fn method(s: &Setup) -> Method<'_> {
    Method::plain(&s.bundle, &s.sampler, &s.energy, &s.plan)
}

/// Every probe frame of the recording in `dir`, with its timestamp (streams record f32 RGB).
pub fn recorded_probe_frames(dir: &Path) -> Vec<(u64, ProbeImage)> {
    let mut reader = relight::pipeline::StreamReader::open(&dir.join("probe.rlr")).unwrap();
    let (mut buf, mut out) = (Vec::new(), Vec::new());
    while let Some(ts) = reader.next(&mut buf).unwrap() {
        let mut img = ProbeImage::new(reader.width, reader.height);
        img.data = relight::pipeline::ProbeData::Linear(
            buf.chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
        );
        out.push((ts, img));
    }
    out
}

/// A written frame: its sequence number and bytes.
pub type Written = (u64, Vec<u8>);

/// A sink that keeps every frame it is given, whole (clones share the frames).
#[derive(Clone, Default)]
pub struct KeepAll(Arc<std::sync::Mutex<Vec<Written>>>);

impl relight::pipeline::Sink for KeepAll {
    fn write(&mut self, f: &VideoFrame) -> Result<(), relight::pipeline::SourceError> {
        self.0.lock().unwrap().push((f.seq, f.data.clone()));
        Ok(())
    }
}

impl KeepAll {
    /// Every frame written so far, with its sequence number.
    pub fn written(&self) -> Vec<Written> {
        self.0.lock().unwrap().clone()
    }

    /// The bytes of every frame written so far.
    pub fn frames(&self) -> Vec<Vec<u8>> {
        self.written().into_iter().map(|(_, d)| d).collect()
    }
}
