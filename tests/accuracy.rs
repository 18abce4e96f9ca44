//! The whole method against the truth renderer under continuous skies (small demo scene).

mod common;

use relight::calib::{DEMO_PROBE, parse_probe};
use relight::env::ProceduralSky;
use relight::eval::world::{World, percentile_green};
use relight::prune::Pruning;
use std::path::Path;

/// One scored frame under procedural sky `sky`, pruned to a 1 % energy budget, the camera's
/// white at 1.1× its 99th percentile (as the demo sets it).
fn scored(world: &mut World<'_>, sky: &str) -> relight::eval::world::Frame {
    let env = ProceduralSky::parse(sky).unwrap();
    let (_, first) = world.camera_linear(&env).unwrap();
    let white = 1.1 * percentile_green(&first, 0.99);
    world
        .frame(
            &env,
            Pruning::ErrorBudget { max_error: 0.01 },
            white,
            1,
            true,
        )
        .unwrap()
}

#[test]
fn composites_match_the_truth_renderer() {
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&p, dir.path(), "a.bundle");
    let probe = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    let mut world = World::new(&p, &bundle, &probe, 16_384);
    for (sky, bound) in [("overcast", 0.03), ("sunny:40:60", 0.10)] {
        let f = scored(&mut world, sky);
        let s = f.score.unwrap();
        eprintln!(
            "{sky}: relative RMSE over the region, 400 cells {:.2} %, pruned to {} cells {:.2} %",
            100.0 * s.full,
            f.pruning.kept.len(),
            100.0 * s.pruned
        );
        // Overcast: the bound. Sunny: a sun is far smaller than a cell, so its shadow blurs
        // over ≈ 8°; the bound only catches a broken pipeline (measured ≈ 5 %).
        assert!(s.full <= bound, "{sky}: {}", s.full);
        // A 1 % energy budget may add about that much error, not more.
        assert!(
            s.pruned <= s.full + 0.015,
            "{sky}: pruned {} vs full {}",
            s.pruned,
            s.full
        );
    }
}

/// The sun as its own source in the demo's harness (`[run] sun`, what `relight demo --pipeline
/// pipelines/demo-sun.toml` runs): under a sun the composite is several times closer to the
/// truth than every cell of the dome is; under overcast no source is found and nothing changes.
#[test]
fn the_sun_as_its_own_source_in_the_demo() {
    let plain = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let bundle = common::baked(&plain, dir.path(), "a.bundle");
    let probe = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap();
    let mut with_sun = common::small_demo();
    with_sun.file.run.sun = Some(relight::sun::SunSettings::default());
    let mut errors = Vec::new();
    for p in [&plain, &with_sun] {
        let mut world = World::new(p, &bundle, &probe, 16_384);
        for sky in ["sunny:40:60", "overcast"] {
            let s = scored(&mut world, sky).score.unwrap();
            errors.push((sky, s.full, s.pruned));
        }
    }
    eprintln!(
        "(sky, every cell, pruned): without the sun {:?}, with {:?}",
        &errors[..2],
        &errors[2..]
    );
    let (sunny, overcast) = (errors[2], errors[3]);
    // Measured here (160×120): 5.26 % pruned, 0.62 % with the sun (640×480: 3.91 and 0.69 %).
    // The bound: below half of every cell's error (the dome's best) and of the plain pruned one.
    assert!(
        sunny.2 < 0.5 * sunny.1 && sunny.2 < 0.5 * errors[0].2,
        "{errors:?}"
    );
    assert_eq!(overcast.2, errors[1].2, "overcast: nothing to take out");
}
