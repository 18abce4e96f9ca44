//! A room's lamps located in space from two probe views (issue 30's reconstruction, for the
//! sources that dominate the light): the synthetic room of `relight bench near`, its probe frames
//! rendered at two positions, each lamp found in both (`SunDetector`) and triangulated.

use glam::DVec3;
use relight::calib::load_probe;
use relight::env::Dark;
use relight::eval::near::synthetic_room;
use relight::eval::synth::render_probe_near;
use relight::near::{LampFix, LocateError, locate_lamps};
use relight::sun::{SunDetector, SunRule};
use std::path::Path;

/// The true lamp centres of the synthetic room (patches 10–13, two squares).
const LAMPS: [DVec3; 2] = [DVec3::new(0.8, 0.5, 1.6), DVec3::new(-0.9, -0.6, 1.3)];

/// The synthetic room with its lamps 8 cm across instead of 20 (the same centres and radiance):
/// seen from 2.4 m, sources of about 1° as the probe's detector is made for (it takes the sky
/// from a ring 3°–6° around the brightest pixel).
fn room_with_small_lamps() -> Vec<relight::near::Patch> {
    let mut room = synthetic_room();
    for (k, centre) in LAMPS.iter().enumerate() {
        for t in &mut room[10 + 2 * k..12 + 2 * k] {
            t.corners = t.corners.map(|c| *centre + (c - *centre) * 0.4);
        }
    }
    room
}

/// The lamps found from the probe at `a` and at `b`, the second position told to the
/// triangulation `told_b` (a calibration error), each frame with multiplicative noise `sigma`.
fn locate(a: DVec3, b: DVec3, told_b: DVec3, sigma: f64) -> Vec<LampFix> {
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let room = room_with_small_lamps();
    let rule = SunRule::lamps();
    let detector = SunDetector::new(&calib, rule);
    let views: Vec<_> = [(a, a, 1u64), (b, told_b, 2)]
        .into_iter()
        .map(|(at, told, seed)| {
            let mut frame = render_probe_near(&Dark, &room, &calib, at, 2);
            for (k, v) in frame.iter_mut().enumerate() {
                let g = relight::rng::gaussian(relight::rng::hash4(seed, k as u64, 0, 0));
                *v *= (1.0 + sigma * g) as f32;
            }
            let mut rest = Vec::new();
            let found = detector.detect_all(&frame, 4, &mut rest);
            (found.into_iter().map(|s| s.sun).collect(), told)
        })
        .collect();
    locate_lamps(&views).unwrap()
}

/// Each true lamp's distance to the nearest fix (m).
fn errors(fixes: &[LampFix]) -> Vec<f64> {
    LAMPS
        .iter()
        .map(|l| {
            fixes
                .iter()
                .map(|f| f.position.distance(*l))
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

#[test]
fn two_views_place_the_lamps_and_the_error_grows_as_the_baseline_shrinks() {
    // The probe 0.5 m up near the room's south-east corner and a second view `b` along +x (both
    // upward fisheyes, 512²), the lamps (8 cm) 2.4 m away; noise 0.4 % a pixel (the bracketed
    // probe's). Measured, the two lamps' errors: baseline 0.05 m 0.6 mm / 11.4 cm, 0.10 m 8.3 mm
    // / 1.3 cm, 0.25 m 2.2 mm / 4.4 cm, 0.50 m 4.0 mm / 1.6 mm. The second lamp lies nearly
    // along the baseline (its direction −0.85, 0.41): its depth is the poorly conditioned one,
    // `δ r² / (b sin γ)` for a direction error `δ` with `γ` the angle between the baseline and the
    // view. The bounds: the 2 cm at 2 m with the 0.5 m baseline, and the 5 cm
    // baseline's worse error above the 0.5 m one's.
    // 2.4 m from both lamps, near the room's south-east corner.
    let a = DVec3::new(1.2, -1.6, 0.5);
    let mut table = Vec::new();
    for b in [0.05, 0.1, 0.25, 0.5] {
        let at = a + DVec3::new(b, 0.0, 0.0);
        let fixes = locate(a, at, at, 0.004);
        assert_eq!(fixes.len(), 2, "baseline {b}: {fixes:?}");
        let e = errors(&fixes);
        eprintln!(
            "baseline {b:.2} m: lamp errors {:.4} m, {:.4} m; gaps {:.4}, {:.4}",
            e[0], e[1], fixes[0].gap, fixes[1].gap
        );
        table.push(e[0].max(e[1]));
    }
    assert!(table[3] < 0.02, "{table:?}");
    assert!(table[0] > table[3], "{table:?}");
    // A calibration error: the second position told 5 mm off along y. To first order that
    // moves a lamp by r·δb/b = 2.4 m × 5 mm / 0.5 m = 2.4 cm (measured 1.2 cm and 3.8 cm, the
    // second lamp's grazing geometry again); the bound 2× the first-order figure.
    let at = a + DVec3::new(0.5, 0.0, 0.0);
    let told = at + DVec3::new(0.0, 0.005, 0.0);
    let e = errors(&locate(a, at, told, 0.004));
    eprintln!("0.5 m, told 5 mm off: {:.4} m, {:.4} m", e[0], e[1]);
    assert!(e[0].max(e[1]) < 0.048, "{e:?}");
}

#[test]
fn one_view_is_refused_with_what_to_do() {
    let err = locate_lamps(&[(Vec::new(), DVec3::ZERO)]).unwrap_err();
    assert_eq!(err, LocateError::Views(1));
    let text = err.to_string();
    assert!(
        text.contains("two probe views") && text.contains("distant"),
        "{text}"
    );
    let same = locate_lamps(&[(Vec::new(), DVec3::ONE), (Vec::new(), DVec3::ONE)]).unwrap_err();
    assert!(matches!(same, LocateError::Baseline(_)), "{same:?}");
}

#[test]
fn two_rays_through_a_point_meet_there_and_skew_ones_at_their_distance() {
    use relight::near::triangulate;
    let p = DVec3::new(0.3, -1.2, 1.7);
    let (a, b) = (DVec3::new(0.0, 0.0, 0.5), DVec3::new(0.8, 0.1, 0.4));
    let (q, gap) = triangulate(a, (p - a).normalize(), b, (p - b).normalize()).unwrap();
    assert!(q.distance(p) < 1e-12 && gap < 1e-12, "{q} {gap}");
    // Two skew lines 0.2 m apart along z: x = 0 through (0, 0, 0) and y = 0 through (0, 0, 0.2)
    // seen from origins in front of the meeting point; the midpoint is (0, 0, 0.1).
    let (q, gap) = triangulate(
        DVec3::new(0.0, -1.0, 0.0),
        DVec3::Y,
        DVec3::new(-1.0, 0.0, 0.2),
        DVec3::X,
    )
    .unwrap();
    assert!((gap - 0.2).abs() < 1e-12 && q.distance(DVec3::new(0.0, 0.0, 0.1)) < 1e-12);
    // Parallel rays give no point; rays that meet behind an origin neither.
    assert!(triangulate(a, DVec3::Z, b, DVec3::Z).is_none());
    assert!(triangulate(a, -(p - a).normalize(), b, (p - b).normalize()).is_none());
}
