//! The oracle of the whole pipeline, in a test binary of its own (its bake would otherwise share
//! the rayon pool with `tests/pipeline.rs`'s live-policy runs and skew their timing).

mod common;

use common::stream::{KeepAll, Written, method, record, setup};
use relight::blend::temporal::{TemporalBlend, TemporalSettings};
use relight::pipeline::{
    Limits, Method, Pace, Policy, ReplayCamera, ReplayProbe, StreamReader, run,
};

/// The oracle of the whole pipeline: a lossless replay's output equals, byte for byte, what the
/// plain functions give on the same inputs — for each camera frame, every probe frame not after it
/// applied in order (the first one in any case), each through sample → choose → blend into fresh
/// sums, then its gain map composited (`Compositor::gain_map` and `apply`, which
/// `tests/composite.rs` holds within one code of `Compositor::composite`; checked here too). Catches plumbing bugs the per-stage tests cannot: a frame lit
/// by the wrong probe frame, sums carried over between updates, buffers reused before they were
/// written.
#[test]
fn lossless_output_equals_the_plain_functions_on_the_same_inputs() {
    let s = setup();
    check(&s, &method(&s));
}

/// The same with `[run] ambient_fill`: the fill's unit frame and mean radiance, every update.
#[test]
fn with_ambient_fill_too() {
    let s = setup();
    let fill = relight::blend::ambient::AmbientFill::new(&s.bundle);
    let m = Method {
        blend: relight::pipeline::Blend::AmbientFill(&fill),
        ..method(&s)
    };
    let filled = check(&s, &m);
    let plain = check(&s, &method(&s));
    // The fill is there: it adds the dropped cells' light, so some output bytes change.
    assert!(filled != plain, "ambient fill changed nothing");
}

/// The same with `[run] temporal`: the plain functions are then a [`TemporalBlend`] fed the same
/// choices, so the output is still equal byte for byte; and against fresh blends it moves by at most
/// the code values its skipped changes are worth.
#[test]
fn with_temporal_reuse_too() {
    let s = setup();
    let m = Method {
        blend: relight::pipeline::Blend::Temporal(TemporalSettings {
            max_error: 1e-3,
            refresh_every: 256,
        }),
        ..method(&s)
    };
    let (reused, incremental) = check_counting(&s, &m);
    let fresh = check(&s, &method(&s));
    // The test means something only if some update was incremental.
    assert!(incremental > 0, "every update was a full blend");
    let worst = reused
        .iter()
        .zip(&fresh)
        .flat_map(|(a, b)| a.1.iter().zip(&b.1).map(|(x, y)| x.abs_diff(*y)))
        .max()
        .unwrap();
    eprintln!(
        "temporal reuse at max-error 1e-3: {incremental} incremental updates, worst byte {worst}"
    );
    // Measured 1 code value; 2 is twice that. A budget of 0.5 (most changes left stale) measured
    // 12.
    assert!(
        worst <= 2,
        "temporal reuse moved the output by {worst} code values"
    );
}

/// A lossless replay of 12 recorded frames through `m`, checked frame by frame against the plain
/// functions; returns the frames.
fn check(s: &common::stream::Setup, m: &Method<'_>) -> Vec<Written> {
    check_counting(s, m).0
}

/// [`check`], and how many of the plain functions' updates were incremental (temporal reuse only).
fn check_counting(s: &common::stream::Setup, m: &Method<'_>) -> (Vec<Written>, usize) {
    use relight::blend::{BlendSums, tiled::blend_into};
    use relight::composite::{CompositePlan, Compositor, GainMap};
    let dir = tempfile::tempdir().unwrap();
    record(s, dir.path(), 12);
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
    let got = got.written();
    assert_eq!(r.frames_out, 12);

    let read_all = |name: &str| {
        let mut reader = StreamReader::open(&dir.path().join(name)).unwrap();
        let mut out = Vec::new();
        let mut buf = Vec::new();
        while let Some(ts) = reader.next(&mut buf).unwrap() {
            out.push((ts, buf.clone()));
        }
        (out, reader.width, reader.height)
    };
    let (cams, w, h) = read_all("camera.rlr");
    let probes = common::stream::recorded_probe_frames(dir.path());
    let compositor = Compositor::default();
    let plan = CompositePlan::new(m.bundle);
    let mut sums: Option<BlendSums> = None;
    let mut temporal = match m.blend {
        relight::pipeline::Blend::Temporal(t) => Some(TemporalBlend::new(t)),
        _ => None,
    };
    let mut incremental = 0;
    let mut next_probe = 0;
    for (k, (ts, frame)) in cams.iter().enumerate() {
        while next_probe < probes.len() && (probes[next_probe].0 <= *ts || sums.is_none()) {
            let (_, c) = m.choose(&probes[next_probe].1).unwrap();
            let mut fresh = BlendSums::default();
            let fill = match m.blend {
                relight::pipeline::Blend::AmbientFill(f) => Some(f),
                _ => None,
            };
            match (fill, &mut temporal) {
                (Some(f), _) => {
                    f.blend(m.bundle, &c.weights, m.energy, &c.report.kept, &mut fresh);
                }
                (None, Some(t)) => {
                    let u = t.update(m.bundle, &c.weights, &c.report.kept, m.energy);
                    incremental += usize::from(!u.full);
                    fresh = t.sums().clone();
                }
                (None, None) => {
                    blend_into(m.bundle, &c.weights, &c.report.kept, &mut fresh);
                }
            }
            sums = Some(fresh);
            next_probe += 1;
        }
        let (mut want, mut oracle, mut map) = (Vec::new(), Vec::new(), GainMap::default());
        let sums = sums.as_ref().unwrap();
        compositor
            .gain_map(&plan, m.bundle, sums, &mut map)
            .unwrap();
        compositor
            .apply(&plan, &map, frame, w, h, &mut want)
            .unwrap();
        assert_eq!(got[k].0, k as u64, "frame order");
        assert!(
            got[k].1 == want,
            "frame {k} differs from the plain functions' composite"
        );
        compositor
            .composite(m.bundle, sums, frame, w, h, &mut oracle)
            .unwrap();
        let worst = want.iter().zip(&oracle).map(|(a, b)| a.abs_diff(*b)).max();
        assert!(
            worst <= Some(1),
            "frame {k}: {worst:?} codes from Compositor::composite"
        );
    }
    (got, incremental)
}
