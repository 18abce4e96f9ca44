//! Light from shadows with a room's near sources (`[near]` with `[run] light = { kind =
//! "shadows" }`, issue 30): the room's objects (walls, ceiling, lamps) as unknowns of the shadow
//! solve beside the dome's cells, the cells the room hides held at 0, through the run's own
//! parts; on the small shadows scene in the synthetic room (all synthetic: the camera frame is
//! the truth renderer's).

mod common;

use relight::assemble::{RunParts, probe_calib};
use relight::blend::BlendSums;
use relight::config::Pipeline;
use relight::env::Dark;
use relight::eval::accuracy::accuracy;
use relight::eval::truth::{Quadrature, render_with};
use relight::pipeline::Lighting;
use relight::stream::{ProbeData, ProbeImage};
use std::path::Path;

/// The small shadows scene in the shipped room, its light from the shadows, `model` the room's.
fn small_room_from_shadows(model: &str) -> Pipeline {
    let text = common::in_the_shipped_room(
        common::Fixture::parse(&relight::demo::small_shadows_text()),
        model,
    )
    .add_toml("run.light", "{ kind = \"shadows\", max-pixels = 3000 }")
    .text();
    Pipeline::from_str(&text, Path::new("pipelines/room-shadows-test.toml")).unwrap()
}

#[test]
fn the_rooms_light_solved_from_the_shadows_with_its_patches() {
    // The camera frame of the small shadows scene lit by the room (the truth renderer, 2 levels of
    // sub-triangles), scaled so that its brightest pixel is 0.9 of full scale; one lighting update
    // of the run's parts: the light from shadows with the room's 7 objects as unknowns
    // (`model = "map"`) against the dome alone (`"distant"`: the room ignored, as without
    // [near]). Measured: with the room 7.3 % / 2.0 % (object / shadow ratio; the lamps come out
    // 0.7–0.9 of their emission, the ceiling 1.4×: the floor's shadows tell the lamps from the
    // ceiling only so well), the dome alone 37.0 % / 15.4 %. The bounds: with the room within
    // 2× of what was measured, and at least 3× better than the dome alone in both.
    let p = small_room_from_shadows("map");
    let far = small_room_from_shadows("distant");
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "s.bundle");
    let room = p.room.clone().unwrap();
    let q = Quadrature::new(&Dark, p.dome.spec().domain, 64)
        .unwrap()
        .with_near(&room.patches, 2);
    let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
    let top = truth
        .without_object
        .iter()
        .map(|v| v[1])
        .fold(0.0f32, f32::max);
    let k = 0.9 / top;
    let frame: Vec<f32> = truth
        .without_object
        .iter()
        .flat_map(|v| v.map(|c| c * k))
        .collect();
    let (w, h) = p.camera.size();
    let update = |p: &Pipeline| -> Lighting {
        let calib = probe_calib(p).unwrap();
        let parts = RunParts::new(p, &bundle, &calib, p.mode(None).unwrap(), &|_| {}).unwrap();
        let method = parts.method(false);
        let mut state = method.new_state();
        let mut lighting = Lighting::default();
        let input = ProbeImage {
            data: ProbeData::Linear(frame.clone()),
            ..ProbeImage::new(w, h)
        };
        method.update(&input, &mut state, &mut lighting).unwrap();
        lighting
    };
    let unscaled = |s: &BlendSums| common::scaled_sums(s, 1.0 / k);
    let (with_room, dome) = (update(&p), update(&far));
    let a = accuracy(&bundle, &unscaled(&with_room.sums), &truth);
    let b = accuracy(&bundle, &unscaled(&dome.sums), &truth);
    eprintln!(
        "with the room {:.2} % / {:.2} %, the dome alone {:.2} % / {:.2} % (sources {} / {})",
        100.0 * a.rel_rmse_object,
        100.0 * a.rel_rmse_shadow,
        100.0 * b.rel_rmse_object,
        100.0 * b.rel_rmse_shadow,
        with_room.kept,
        dome.kept
    );
    assert!(a.rel_rmse_object < 0.146, "{}", a.rel_rmse_object);
    assert!(a.rel_rmse_shadow < 0.04, "{}", a.rel_rmse_shadow);
    assert!(b.rel_rmse_object > 3.0 * a.rel_rmse_object);
    assert!(b.rel_rmse_shadow > 3.0 * a.rel_rmse_shadow);
    // The room hides every cell: only the 14 patches carry light.
    assert_eq!(with_room.kept, 14, "{} sources", with_room.kept);
}
