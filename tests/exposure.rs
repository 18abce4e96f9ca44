//! A camera that adjusts itself (issue 27): the synthetic day's camera at half its calibrated
//! exposure, which doubles a second into the run, as a webcam's auto exposure does (from below:
//! doubling the calibrated exposure would clip the sunlit floor the gain is read from). With
//! `camera_gain = "track"` the object's pixels follow the camera within a second, and the report
//! gives the gain; with the gain fixed the object stays where it was against a scene twice as
//! bright.

mod common;

use common::stream::{KeepAll, Setup, setup};
use relight::composite::exposure::ExposureTracker;
use relight::eval::synthetic::{SyntheticCamera, SyntheticProbe};
use relight::pipeline::{
    CameraSource, Limits, Method, Policy, RunReport, SourceError, VideoFrame, run,
};

const FPS: f64 = 30.0;
const FRAMES: u64 = 60;
/// The exposure doubles at frame 30 (1 s).
const JUMP: u64 = 30;

/// The synthetic camera with its exposure multiplied by `before` until frame `at`, by `after`
/// from then on (linear light, clipped at the sensor's full scale, re-encoded to sRGB).
struct JumpCamera {
    inner: SyntheticCamera,
    at: u64,
    before: f32,
    after: f32,
}

impl CameraSource for JumpCamera {
    fn size(&self) -> (u32, u32) {
        self.inner.size()
    }

    fn next(&mut self, frame: &mut VideoFrame) -> Result<bool, SourceError> {
        if !self.inner.next(frame)? {
            return Ok(false);
        }
        let factor = if frame.seq >= self.at {
            self.after
        } else {
            self.before
        };
        if factor != 1.0 {
            let decode = relight::color::srgb8_to_linear_table();
            let encoder = relight::color::Srgb8Encoder::default();
            for b in frame.data.iter_mut() {
                *b = encoder.encode((factor * decode[*b as usize]).min(1.0));
            }
        }
        Ok(true)
    }
}

fn composites(s: &Setup, before: f32, track: bool) -> (Vec<Vec<u8>>, RunReport) {
    let sink = KeepAll::default();
    let mut method = Method::plain(&s.bundle, &s.sampler, &s.energy, &s.plan);
    method.track_exposure = track;
    let report = run(
        &method,
        Box::new(JumpCamera {
            inner: SyntheticCamera::new(s.day.clone(), FPS).unwrap(),
            at: JUMP,
            before,
            after: 1.0,
        }),
        Box::new(SyntheticProbe::new(s.day.clone(), 10.0).unwrap()),
        Box::new(sink.clone()),
        Policy::Lossless,
        Limits {
            frames: Some(FRAMES),
            ..Limits::default()
        },
        2,
    )
    .unwrap();
    let frames = sink.frames();
    assert_eq!(frames.len(), FRAMES as usize);
    (frames, report)
}

#[test]
fn the_object_follows_a_camera_whose_exposure_doubles() {
    let s = setup();
    let object = ExposureTracker::new(&s.plan).object_pixels().to_vec();
    assert!(object.len() > 100);
    let decode = relight::color::srgb8_to_linear_table();
    // The truth: the object as it is composited when the camera holds its calibrated exposure
    // (tracked too, so that both carry the same mismatch between the scene model and the
    // synthetic world), times the camera's exposure: compared where the truth did not clip (the
    // sunlit ball is above full scale in places at the calibrated exposure).
    let (steady, steady_report) = composites(&s, 1.0, true);
    let (tracked, report) = composites(&s, 0.5, true);
    let (fixed, _) = composites(&s, 0.5, false);
    let ratio = |frames: &[Vec<u8>]| -> Vec<f64> {
        frames
            .iter()
            .zip(&steady)
            .enumerate()
            .map(|(k, (f, t))| {
                let exposure = if k as u64 >= JUMP { 1.0 } else { 0.5 };
                let (mut got, mut want) = (0.0f64, 0.0f64);
                for &p in &object {
                    for c in 0..3 {
                        let i = 3 * p as usize + c;
                        if t[i] < 250 && f[i] < 250 {
                            got += f64::from(decode[f[i] as usize]);
                            want += exposure * f64::from(decode[t[i] as usize]);
                        }
                    }
                }
                got / want
            })
            .collect()
    };
    let (tracked, fixed) = (ratio(&tracked), ratio(&fixed));
    let gain = report.camera_gain.expect("the report gives the gain");
    eprintln!("tracked object / truth per frame: {tracked:.4?}");
    eprintln!("fixed: {fixed:.4?}");
    eprintln!(
        "gain: {gain:?}; at the calibrated exposure: {:?}",
        steady_report.camera_gain
    );
    // The bound: within 2 % of the truth again within one second (30 frames) of the
    // jump, and from then on; before it, too (the tracker has had the dim camera from the start).
    // Measured: within 0.57 % before the jump, and the first frame after it already at the
    // truth (the gain is read from each frame itself).
    let settle = (JUMP + FPS as u64) as usize;
    for (k, r) in tracked.iter().enumerate() {
        if k < JUMP as usize || k >= settle {
            assert!((r - 1.0).abs() < 0.02, "frame {k}: {r}");
        }
    }
    // Without tracking the object is twice as bright as it should be before the jump.
    let fixed_before = fixed[..JUMP as usize].iter().sum::<f64>() / JUMP as f64;
    assert!(fixed_before > 1.8, "{fixed_before}");
    // The gain doubled, per channel, within the estimate's spread (the light it is read against
    // changes with the fast synthetic day: its 2 s period).
    for c in 0..3 {
        let jump = gain.last[c] / gain.min[c];
        assert!((jump - 2.0).abs() < 0.2, "channel {c}: {gain:?}");
    }
    assert!(gain.estimates >= FRAMES - 1, "{gain:?}");
    assert!(gain.tracked && !gain.holds_calibration);
}

/// The probe path's check (issue 32): with the gain fixed, the run still measures it. At the
/// calibrated exposure it stays within `GAIN_DRIFT` of 1 and nothing is said; a camera at half
/// its exposure for the first second is reported and warned about, and its object is left as
/// the light says.
#[test]
fn a_fixed_gain_is_measured_and_a_drift_warned_about() {
    use relight::composite::exposure::{GAIN_DRIFT, SUSTAINED_DRIFT};
    let s = setup();
    let (_, steady) = composites(&s, 1.0, false);
    let g = steady.camera_gain.expect("measured with the gain fixed");
    let spread = (0..3)
        .map(|c| (g.min[c] - 1.0).abs().max((g.max[c] - 1.0).abs()))
        .fold(0.0f32, f32::max);
    eprintln!("calibrated camera, gain fixed: {g:?}, largest distance from 1: {spread:.4}");
    assert!(!g.tracked && g.holds_calibration, "{g:?}");
    let steady_min = g.min[1];
    // Off by up to 12 % for a few frames (the light a probe frame late under the 2-second day),
    // never for `SUSTAINED_DRIFT` in a row.
    assert!(
        spread < 2.0 * GAIN_DRIFT && g.longest_drift < SUSTAINED_DRIFT,
        "{g:?}"
    );
    assert!(
        !steady.warnings.iter().any(|w| w.contains("camera's gain")),
        "{:?}",
        steady.warnings
    );
    let (_, dim) = composites(&s, 0.5, false);
    let g = dim.camera_gain.expect("measured");
    eprintln!("half exposure for a second, gain fixed: {g:?}");
    assert!(
        !g.holds_calibration && g.drift_since_frame == Some(0),
        "{g:?}"
    );
    // The dim second reads half of what the calibrated camera read at its lowest (measured
    // 0.4696 against 0.5 × 0.9433: 0.4 % apart; the 2 % bound is the tracked test's).
    assert!((g.min[1] / (0.5 * steady_min) - 1.0).abs() < 0.02, "{g:?}");
    assert!(
        dim.warnings
            .iter()
            .any(|w| w.contains("camera's gain") && w.contains("camera_gain = \"track\"")),
        "{:?}",
        dim.warnings
    );
}
