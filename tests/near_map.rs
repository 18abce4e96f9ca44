//! The radiance map (issue 30, paper §2.1) with a room mesh given: each patch's radiance from
//! the probe's pixels that see it from where the probe stands, the patches' frames beside the
//! blend, against the truth renderer's near sources — and the distant model of the same probe
//! frame (today's: every probe pixel a direction at infinity) beside it.

mod common;

use glam::DVec3;
use relight::calib::load_probe;
use relight::config::Pipeline;
use relight::demo::small_shadows_text;
use relight::env::Dark;
use relight::eval::near::{
    NearRow, NearSampling, PROBE_POSITION, SYNTHETIC_LAMP_PATCHES, TwoViews, measure,
    synthetic_room,
};
use relight::eval::synth::render_probe_near;
use relight::near::{Patch, RadianceMap};
use std::path::Path;

#[test]
fn the_map_gives_each_patch_of_the_room_its_radiance() {
    // The synthetic room of `relight bench near` (walls, ceiling, two 20 cm lamps) seen by the
    // demo's 512² upward fisheye 0.8 m up. Each patch's radiance is what it emits: the probe's
    // pixels along its edges also see the patch beside it, and the map unmixes them by their
    // footprints' fractions on 4² rays (the probe frame is rendered on 2² others): measured at
    // most 0.64 % off for the lamps (a 20 cm lamp is 8 pixels across here, ringed by ceiling;
    // 6.5 % in a first version that gave each pixel to the patch its centre sees) and 1.2 % for the walls (the one
    // behind a lamp); bounds 2× those.
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let patches = synthetic_room();
    let probe = render_probe_near(&Dark, &patches, &calib, PROBE_POSITION, 2);
    let map = RadianceMap::new(patches.clone(), &calib, PROBE_POSITION);
    assert_eq!(map.unseen(), 0, "the probe sees every patch of the room");
    let radiance = map.radiance(&probe);
    for (i, (got, patch)) in radiance.iter().zip(&patches).enumerate() {
        let rel = ((*got - patch.radiance).abs() / patch.radiance).max_element();
        let bound = if i >= 10 { 0.013 } else { 0.025 };
        eprintln!("patch {i}: {:.1} pixels, {rel:.2e} off", map.coverage(i));
        assert!(rel < bound, "patch {i}: {got} vs {}", patch.radiance);
    }
    let beyond = map.beyond(&probe);
    assert!(
        beyond.iter().all(|v| *v == 0.0),
        "a closed room leaves nothing beyond the map"
    );
}

#[test]
fn a_room_lit_through_its_radiance_map_matches_the_truth_where_the_distant_probe_does_not() {
    // `relight bench near --quick --offsets 0,1`: the small shadows scene (160×120) in the
    // synthetic room, the probe frame lighting it two ways, each blended with the bundle and
    // scored against the truth renderer lit by the room's patches (4³ exact sub-triangles
    // each): `distant` (the frame on the dome's 400 cells, every pixel at infinity) and `map`
    // (each patch's radiance from the frame through the map, its frames at 8² samples a pixel
    // beside the dome). Then the object moved 1 m across the room (the probe staying).
    // Measured: at 0 m map 0.96 % / 0.53 % (object / shadow ratio), distant 47.3 % / 9.45 %;
    // at 1 m map 1.72 % / 0.70 % (the frames' 8² samples of a lamp now 0.8 m away: 0.55 % /
    // 0.31 % at 16²), distant 64.1 % / 11.6 %. The bounds: the map's object within the issue's
    // 2 % and both its errors within 2× of what was measured; the distant model at least 3×
    // worse in both (the goal), and its object error grows as the object moves away
    // from the probe while the map's stays within its sampling noise.
    let p = Pipeline::from_str(&small_shadows_text(), Path::new("tests/near-map.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "near-map.bundle");
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let room = synthetic_room();
    let sampling = NearSampling {
        side: 8,
        truth_levels: 3,
        two_views: Some(TwoViews {
            step: DVec3::new(0.5, 0.0, 0.0),
            lamp_patches: SYNTHETIC_LAMP_PATCHES,
        }),
        reconstruct: None,
    };
    let rows: Vec<Vec<NearRow>> = [0.0, 1.0]
        .map(|x| {
            measure(
                &p,
                &bundle,
                &calib,
                (&room, PROBE_POSITION),
                DVec3::new(x, 0.0, 0.0),
                sampling,
                &|_| {},
            )
        })
        .into();
    for r in &rows {
        let [distant, map, located] = &r[..] else {
            panic!("three rows: {r:?}")
        };
        assert_eq!(located.model, "map-located");
        // Located from two views 0.5 m apart: the lamps 1.4 cm off, the object 2.4 % (0 m) and
        // 3.0 % (1 m), the shadow ratio 0.60 % and 0.80 % from the truth (a lamp's shape is
        // guessed: a horizontal square of the area the two views saw); bounds 2× the worse, and
        // still 3× better than the distant model.
        assert!(located.lamp_error_m < 0.028, "{located:?}");
        assert!(
            located.rel_rmse_object < 0.061 && located.rel_rmse_shadow < 0.016,
            "{located:?}"
        );
        assert!(
            distant.rel_rmse_object > 3.0 * located.rel_rmse_object
                && distant.rel_rmse_shadow > 3.0 * located.rel_rmse_shadow,
            "{located:?}"
        );
        eprintln!(
            "moved {:.1} m: map {:.2} % / {:.2} %, distant {:.2} % / {:.2} % (object / shadow ratio)",
            map.offset_m,
            100.0 * map.rel_rmse_object,
            100.0 * map.rel_rmse_shadow,
            100.0 * distant.rel_rmse_object,
            100.0 * distant.rel_rmse_shadow
        );
        assert_eq!(
            (distant.model.as_str(), map.model.as_str()),
            ("distant", "map")
        );
        assert!(map.rel_rmse_object < 0.02, "{map:?}");
        assert!(
            distant.rel_rmse_object > 3.0 * map.rel_rmse_object
                && distant.rel_rmse_shadow > 3.0 * map.rel_rmse_shadow,
            "map {map:?}, distant {distant:?}"
        );
        assert_eq!(map.sources, distant.sources + room.len());
    }
    let (d0, m0, d1, m1) = (&rows[0][0], &rows[0][1], &rows[1][0], &rows[1][1]);
    assert!(
        m0.rel_rmse_object < 0.0192 && m0.rel_rmse_shadow < 0.0106,
        "{m0:?}"
    );
    assert!(
        m1.rel_rmse_object < 0.02 && m1.rel_rmse_shadow < 0.014,
        "{m1:?}"
    );
    assert!(
        d1.rel_rmse_object > 1.2 * d0.rel_rmse_object,
        "{d0:?} {d1:?}"
    );
}

#[test]
fn a_patch_the_probe_cannot_see_takes_its_neighbours_light() {
    // A small patch just above the ceiling, sharing a corner with both ceiling triangles: every
    // ray from the probe meets the ceiling first. The map says one patch is unseen and gives it
    // the area-weighted mean of the patches sharing a corner with it.
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let z = 2.5;
    let c = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
    let mut patches = Patch::quad(
        c(-2.0, -2.0, z),
        c(2.0, -2.0, z),
        c(2.0, 2.0, z),
        c(-2.0, 2.0, z),
        DVec3::ZERO,
    )
    .to_vec();
    patches[0].radiance = DVec3::new(1.0, 2.0, 3.0);
    patches[1].radiance = DVec3::new(3.0, 2.0, 1.0);
    patches.push(Patch::new(
        c(-2.0, -2.0, z),
        c(-1.5, -2.0, z + 0.1),
        c(-2.0, -1.5, z + 0.1),
        DVec3::ONE,
    ));
    let position = DVec3::new(0.0, 0.0, 0.8);
    let map = RadianceMap::new(patches.clone(), &calib, position);
    // Rendered on the map's own 4² sub-pixel rays: the unmixing is then exact.
    let probe = render_probe_near(&Dark, &patches, &calib, position, 4);
    assert_eq!(map.unseen(), 1, "the patch above the ceiling");
    assert!(map.coverage(2) < 0.5, "{}", map.coverage(2));
    let got = map.radiance(&probe);
    // Both ceiling triangles have the same area: the hidden patch is their plain mean.
    let want = (patches[0].radiance + patches[1].radiance) / 2.0;
    assert!(
        (got[2] - want).abs().max_element() < 1e-6,
        "{} vs {want}",
        got[2]
    );
    // And where the probe sees the ceiling it says what the ceiling emits.
    assert!(
        (got[0] - patches[0].radiance).abs().max_element() < 1e-5,
        "{}",
        got[0]
    );
}
