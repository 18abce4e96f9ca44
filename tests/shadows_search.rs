//! The suns found in the shadows, searched off the lighting thread (live `[run] light = { kind =
//! "shadows" }` with `[run] sun`): between searches a frame is solved with the disks found so far
//! (the dome alone before the first) and the solver says when a search is due; a copy searched
//! elsewhere and installed gives the lighting the same disks as the search made in place.

mod common;

use relight::config::Pipeline;
use relight::demo::small_shadows_text;
use relight::inverse::{ShadowSettings, SunSearch};
use std::path::Path;

#[test]
fn a_search_made_on_a_copy_gives_the_same_disks_as_one_made_in_place() {
    use relight::env::open_environment;
    use relight::eval::truth::{Quadrature, render_with};
    let dir = tempfile::tempdir().unwrap();
    let p = Pipeline::from_str(&small_shadows_text(), Path::new("tests/shadows.toml")).unwrap();
    let b = common::baked(&p, dir.path(), "s.bundle");
    let env = open_environment("sunny:40:60").unwrap();
    let q = Quadrature::new(env.as_ref(), p.dome.spec().domain, 4096).unwrap();
    let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
    // Linear camera units: the brightest pixel at 0.9 of full scale (no noise: the comparison
    // below is of one computation made twice).
    let top = truth
        .without_object
        .iter()
        .flatten()
        .fold(0.0f32, |m, v| m.max(*v));
    let frame: Vec<[f32; 3]> = truth
        .without_object
        .iter()
        .map(|v| v.map(|c| 0.9 * c / top))
        .collect();
    let search = SunSearch::default();
    let fresh = relight::assemble::shadow_light(&p, &b, ShadowSettings::default()).unwrap();

    // In place, as `relight still` and a lossless replay run it.
    let mut in_place = fresh.clone();
    let want = in_place.estimate_with_suns(&frame, &p.camera, &p.scene, &search);
    assert_eq!(want.suns.len(), 1, "the sun is found: {:?}", want.suns);

    // Live: before any search the dome alone, and a search is due.
    let mut live = fresh.clone();
    let (first, due) = live.estimate_between_searches(&frame, &search);
    assert!(due, "no search made yet");
    assert!(first.suns.is_empty() && first.sun_evaluations == 0);
    let dome_only = fresh.clone().estimate(&frame);
    assert_eq!(first.radiance, dome_only.radiance, "the dome alone");

    // The sun stage searches a copy (made after the live solver's first frame, as the lighting
    // stage sends it), and the lighting stage installs it.
    let mut copy = live.clone();
    let searched = copy.estimate_with_suns(&frame, &p.camera, &p.scene, &search);
    assert!(searched.sun_evaluations > 0);
    live = copy;
    let (next, due) = live.estimate_between_searches(&frame, &search);
    assert!(!due, "searched just now, the residual as it was");
    assert_eq!(next.sun_evaluations, 0, "no search on the lighting thread");
    assert_eq!(next.suns.len(), 1);
    let angle = next.suns[0]
        .direction
        .normalize()
        .dot(want.suns[0].direction.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    // The same search on the same frame and observation: the same direction, up to the warm
    // start's rounding (the copy's first frame was solved once more before it).
    assert!(angle < 1e-6, "{angle}° between the two searches' suns");
    let rel = (next.suns[0].radiance.y - want.suns[0].radiance.y).abs() / want.suns[0].radiance.y;
    assert!(rel < 1e-6, "disk radiance differs by {rel}");

    // Due again on the `research_every`-th update after the search (one made above).
    for _ in 2..search.research_every {
        assert!(!live.estimate_between_searches(&frame, &search).1);
    }
    assert!(live.estimate_between_searches(&frame, &search).1);
}
