//! The radiance map (issue 30, paper §2.1) with a room mesh given: each patch's radiance from
//! the probe's pixels that see it from where the probe stands, the patches' frames beside the
//! blend, against the truth renderer's near sources — and the distant model of the same probe
//! frame (today's: every probe pixel a direction at infinity) beside it.

mod common;

use glam::{DVec3, Vec3};
use relight::calib::load_probe;
use relight::config::Pipeline;
use relight::demo::small_shadows_text;
use relight::env::Environment;
use relight::eval::synth::render_probe_near;
use relight::eval::truth::{Quadrature, render_with};
use relight::near::{NearFrames, Patch, RadianceMap};
use relight::probe::{ProbeFrame, ProbeSampler};
use std::path::Path;

/// No light from beyond the room.
struct Dark;

impl Environment for Dark {
    fn radiance(&self, _: DVec3) -> DVec3 {
        DVec3::ZERO
    }
}

/// The two triangles of the quad `a b c d` (corners in order), of radiance `l`.
fn quad(a: DVec3, b: DVec3, c: DVec3, d: DVec3, l: DVec3) -> [Patch; 2] {
    [Patch::new(a, b, c, l), Patch::new(a, c, d, l)]
}

/// A closed room around the small shadows scene (4 × 4.8 m, 2.5 m high; the floor is the scene's
/// ground): four walls of different colours, a ceiling, and two 20 cm lamps 1.3 and 1.6 m up,
/// 1.0–1.1 m from the stool.
fn room() -> Vec<Patch> {
    let (x0, x1, y0, y1, z1) = (-2.0, 2.0, -2.6, 2.2, 2.5);
    let c = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
    let mut out = Vec::new();
    out.extend(quad(
        c(x0, y0, 0.0),
        c(x1, y0, 0.0),
        c(x1, y0, z1),
        c(x0, y0, z1),
        DVec3::new(0.30, 0.28, 0.25),
    ));
    out.extend(quad(
        c(x0, y1, 0.0),
        c(x1, y1, 0.0),
        c(x1, y1, z1),
        c(x0, y1, z1),
        DVec3::new(0.20, 0.30, 0.45),
    ));
    out.extend(quad(
        c(x0, y0, 0.0),
        c(x0, y1, 0.0),
        c(x0, y1, z1),
        c(x0, y0, z1),
        DVec3::new(0.45, 0.30, 0.20),
    ));
    out.extend(quad(
        c(x1, y0, 0.0),
        c(x1, y1, 0.0),
        c(x1, y1, z1),
        c(x1, y0, z1),
        DVec3::new(0.25, 0.35, 0.25),
    ));
    out.extend(quad(
        c(x0, y0, z1),
        c(x1, y0, z1),
        c(x1, y1, z1),
        c(x0, y1, z1),
        DVec3::splat(0.5),
    ));
    for (centre, l) in [
        (c(0.8, 0.5, 1.6), DVec3::new(40.0, 36.0, 30.0)),
        (c(-0.9, -0.6, 1.3), DVec3::new(30.0, 30.0, 34.0)),
    ] {
        let h = 0.1;
        out.extend(quad(
            centre + c(-h, -h, 0.0),
            centre + c(h, -h, 0.0),
            centre + c(h, h, 0.0),
            centre + c(-h, h, 0.0),
            l,
        ));
    }
    out
}

#[test]
fn a_room_lit_through_its_radiance_map_matches_the_truth_where_the_distant_probe_does_not() {
    // The probe (the demo's 512² upward fisheye) stands 0.8 m up, 0.6 m from the stool; the
    // camera frame is the small shadows scene's. Three lights of the same probe frame, each
    // blended with the bundle and scored against the truth renderer lit by the room's patches
    // (4³ exact sub-triangles each):
    // - `distant`: the probe frame sampled on the dome's 400 cells (every pixel at infinity);
    // - `map`: each patch's radiance from the pixels that see it (`RadianceMap`), its frames
    //   (`NearFrames`, 8² samples a pixel) beside the dome, which gets the pixels beyond the map
    //   (none: the room is closed).
    // Measured: map 0.96 % / 0.53 % (object / shadow ratio), distant 47.3 % / 9.45 %. The bounds:
    // the map at most 2× what was measured (the object's is then the 2 %), the distant
    // model at least 3× worse in both (the goal).
    let p = Pipeline::from_str(&small_shadows_text(), Path::new("tests/near-map.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "near-map.bundle");
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let patches = room();
    let position = DVec3::new(0.35, 0.55, 0.8);
    let probe = render_probe_near(&Dark, &patches, &calib, position, 2);
    let q = Quadrature::new(&Dark, relight::dome::Domain::UpperHemisphere, 64)
        .unwrap()
        .with_near(&patches, 3);
    let truth = render_with(&p.camera, &p.scene, &q, &|_| {});
    let sampler = ProbeSampler::new(&calib, &p.dome);
    let sample = |frame: &[f32]| {
        sampler
            .sample(&ProbeFrame::Linear {
                width: calib.lens.width,
                height: calib.lens.height,
                data: frame,
            })
            .unwrap()
            .radiance
    };
    let distant = common::blend_all(&bundle, &sample(&probe));
    let distant = relight::eval::accuracy::accuracy(&bundle, &distant, &truth);

    let map = RadianceMap::new(patches.clone(), &calib, position);
    assert_eq!(map.unseen(), 0, "the probe sees every patch of the room");
    let radiance = map.radiance(&probe);
    // Each patch's radiance is what it emits: the probe's pixels along its edges also see the
    // patch beside it, and the map unmixes them by their footprints' fractions on 4² rays (the
    // probe frame was rendered on 2² others): measured at most 0.64 % off for the lamps (a 20 cm
    // lamp is 8 pixels across here, ringed by ceiling; 6.5 % with each pixel given to the patch
    // its centre sees) and 1.2 % for the walls (the one behind a lamp); bounds 2× those.
    for (i, (got, patch)) in radiance.iter().zip(&patches).enumerate() {
        let rel = ((*got - patch.radiance).abs() / patch.radiance).max_element();
        let bound = if i >= 10 { 0.013 } else { 0.025 };
        eprintln!("patch {i}: {:.1} pixels, {rel:.2e} off", map.coverage(i));
        assert!(rel < bound, "patch {i}: {got} vs {}", patch.radiance);
    }
    let beyond = sample(&map.beyond(&probe));
    assert!(
        beyond.iter().all(|r| *r == Vec3::ZERO),
        "a closed room leaves the dome dark"
    );
    let mut sums = common::blend_all(&bundle, &beyond);
    for (k, (patch, l)) in patches.iter().zip(&radiance).enumerate() {
        NearFrames::render(&p.camera, &p.scene, &bundle, patch, 8, k as u64)
            .add_to(l.as_vec3(), &mut sums);
    }
    let mapped = relight::eval::accuracy::accuracy(&bundle, &sums, &truth);
    eprintln!(
        "a room of near patches: map {:.2} % / {:.2} %, distant {:.2} % / {:.2} % (object / shadow ratio)",
        100.0 * mapped.rel_rmse_object,
        100.0 * mapped.rel_rmse_shadow,
        100.0 * distant.rel_rmse_object,
        100.0 * distant.rel_rmse_shadow
    );
    assert!(
        mapped.rel_rmse_object < 0.02 && mapped.rel_rmse_shadow < 0.011,
        "{mapped:?}"
    );
    assert!(
        distant.rel_rmse_object > 3.0 * mapped.rel_rmse_object
            && distant.rel_rmse_shadow > 3.0 * mapped.rel_rmse_shadow,
        "map {mapped:?}, distant {distant:?}"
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
    let mut patches = quad(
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
