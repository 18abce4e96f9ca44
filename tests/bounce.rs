//! Diffuse interreflection (`[bake] bounces`): the bake's estimator and the truth renderer's path
//! tracer against a closed form, the RGB bundle's blend against its reference, and the composite's
//! ratio above 1 where the object lights the floor.

mod common;

use glam::{DVec3, Vec3};
use relight::bake::{BounceSettings, bounced_transport, cosine_integrals, point_transport};
use relight::blend::{BlendSums, reference, tiled};
use relight::bundle::PlaneSet;
use relight::composite::Compositor;
use relight::dome::{Domain, Dome, DomeSpec};
use relight::env::CellsEnv;
use relight::eval::truth::{Quadrature, TruthBounces};
use relight::scene::{Scene, SceneSpec, SurfaceKind, SurfacePoint};

const WALL: [f64; 3] = [0.8, 0.4, 0.2];
const GROUND: f64 = 0.5;

/// A ground plane of albedo 0.5 in front of a vertical wall (a proxy, 400 m × 200 m, front face at
/// y = 0, albedo [`WALL`]); the virtual object is a small ball far behind the points, so it
/// changes nothing at them.
///
/// Closed form under a uniform unit sky, for a ground point in front of an infinite wall: the
/// wall hides half the hemisphere on the wall's side, so the direct transport is `Σ T = 1/2`;
/// the wall sees half sky and half ground, so its own direct transport is 1/2 and its radiance
/// `ρ_w/2`; the ground gets that over the half it covers: `+ρ_w/4` after one bounce. After two,
/// the wall is also lit by the ground (radiance `ρ_g/2` over its lower half): `+ρ_w ρ_g/8`.
fn wall_scene() -> Scene {
    let text = format!(
        r#"
ground = {{ material = {{ albedo = [{GROUND}, {GROUND}, {GROUND}] }} }}
[[object]]
shape = {{ sphere = {{ radius = 0.05 }} }}
position = [0.0, -60.0, 0.5]
material = {{ albedo = [0.5, 0.5, 0.5] }}
[[proxy]]
shape = {{ box = {{ size = [400.0, 10.0, 200.0] }} }}
position = [0.0, 5.0, 100.0]
material = {{ albedo = [{}, {}, {}] }}
"#,
        WALL[0], WALL[1], WALL[2]
    );
    let spec: SceneSpec = toml::from_str(&text).expect("scene");
    Scene::build(&spec, std::path::Path::new("tests/bounce.rs")).expect("build")
}

fn ground_point(x: f32, y: f32) -> SurfacePoint {
    SurfacePoint {
        position: Vec3::new(x, y, 0.0),
        normal: Vec3::Z,
        geometric_normal: Vec3::Z,
        albedo: Vec3::splat(GROUND as f32),
        specular: None,
        kind: SurfaceKind::Ground,
        t: 1.0,
    }
}

/// Points 0.2–1.2 m in front of the wall.
fn points() -> Vec<SurfacePoint> {
    (0..40)
        .map(|k| ground_point(0.37 * k as f32 - 7.0, -0.2 - 0.025 * k as f32))
        .collect()
}

fn closed_form(bounces: u32) -> [f64; 3] {
    std::array::from_fn(|c| {
        0.5 + if bounces >= 1 { WALL[c] / 4.0 } else { 0.0 }
            + if bounces >= 2 {
                WALL[c] * GROUND / 8.0
            } else {
                0.0
            }
    })
}

#[test]
fn the_bakes_bounces_match_the_walls_closed_form() {
    let scene = wall_scene();
    let dome = Dome::new(DomeSpec {
        cells: 100,
        domain: Domain::UpperHemisphere,
    })
    .unwrap();
    let ground = cosine_integrals(&dome, DVec3::Z);
    for bounces in [1, 2] {
        let settings = BounceSettings {
            bounces,
            samples: 64,
            batch: 16,
            tolerance: 0.0,
            secondary_strata: 2,
        };
        let mut mean = [0.0f64; 3];
        let pts = points();
        for (k, p) in pts.iter().enumerate() {
            let direct = point_transport(&scene, &dome, &ground, p, (4, None), 7, k as u64, None);
            let t = bounced_transport(
                &scene, &dome, &ground, p, &direct, settings, 7, k as u64, true,
            );
            // Under a uniform sky every cell's weight is 1: the sum over cells, per channel.
            for (c, m) in mean.iter_mut().enumerate() {
                let s: f64 = (0..dome.len())
                    .map(|i| f64::from(t.without_object[3 * i + c]))
                    .sum();
                *m += s / pts.len() as f64;
            }
            // The far ball (0.05 m at 60 m) changes next to nothing here: the worlds share
            // their paths but for the few aimed at the ball.
            let (so, ss): (f32, f32) = (t.with_object.iter().sum(), t.without_object.iter().sum());
            assert!((so - ss).abs() < 1e-6 * ss, "point {k}: {so} vs {ss}");
        }
        let want = closed_form(bounces);
        for c in 0..3 {
            // Measured: within 0.0027 of the closed form (1 and 2 bounces, all channels; 0.0042
            // with one 64-point lattice instead of 4 batches of 16). The bound, 0.012, is 3× the
            // larger: dropping the second bounce (ρ_w ρ_g/8 = 0.05 in red,
            // 0.025 in green), or the wall's colour (0.15 between red and blue), fails it.
            let err = (mean[c] - want[c]).abs();
            assert!(
                err < 0.012,
                "{bounces} bounces, channel {c}: {:.4} vs closed form {:.4}",
                mean[c],
                want[c]
            );
            eprintln!(
                "bake, {bounces} bounces, channel {c}: {:.4} vs {:.4} (err {err:.4})",
                mean[c], want[c]
            );
        }
    }
}

/// A post (0.12 × 0.12 × 0.6 m, albedo 0.5) standing on the ground, the virtual object a small
/// ball far away: the real occluder beside a floor that the light from shadows observes.
fn post_scene() -> Scene {
    let text = r#"
ground = { material = { albedo = [0.5, 0.5, 0.5] } }
[[object]]
shape = { sphere = { radius = 0.05 } }
position = [0.0, -60.0, 0.5]
material = { albedo = [0.5, 0.5, 0.5] }
[[proxy]]
shape = { box = { size = [0.12, 0.12, 0.6] } }
position = [0.0, 0.0, 0.3]
material = { albedo = [0.5, 0.5, 0.5] }
"#;
    let spec: SceneSpec = toml::from_str(text).expect("scene");
    Scene::build(&spec, std::path::Path::new("tests/bounce.rs")).expect("build")
}

/// The form factor from a ground point `p` (normal +z) to a face of the post, `∫ cosθ_p cosθ_q /
/// (π r²) dA`, by the midpoint rule on 300² patches (the face is convex and nothing stands
/// between: exact but for the rule's O(h²), far below the bounds): centre `c`, half-extent
/// vectors `u` (horizontal) and `v` (vertical), outward normal `n`.
fn face_form_factor(p: DVec3, c: DVec3, u: DVec3, v: DVec3, n: DVec3) -> f64 {
    let k = 300;
    let da = 4.0 * u.length() * v.length() / f64::from(k * k);
    let mut f = 0.0;
    for a in 0..k {
        for b in 0..k {
            let s = (f64::from(a) + 0.5) / f64::from(k) * 2.0 - 1.0;
            let t = (f64::from(b) + 0.5) / f64::from(k) * 2.0 - 1.0;
            let d = c + u * s + v * t - p;
            let r2 = d.length_squared();
            let (cp, cq) = (d.z, -n.dot(d));
            if cp > 0.0 && cq > 0.0 {
                f += cp * cq / (std::f64::consts::PI * r2 * r2) * da;
            }
        }
    }
    f
}

#[test]
fn a_posts_bounced_light_on_the_floor_is_its_faces_form_factor() {
    // Closed form under a uniform unit sky, one bounce: every face of the post sees the sky over
    // its upper quarter-sphere and the (unlit, after one bounce) ground below, so its radiance is
    // ρ/2 everywhere on it; a ground point's bounced transport is then `ρ/2 · Σ F` over the faces
    // it is in front of (a convex box: those are wholly in view). 48 points 1–30 cm from the
    // post's faces, on all four sides and at its corners.
    let scene = post_scene();
    let dome = Dome::new(DomeSpec {
        cells: 100,
        domain: Domain::UpperHemisphere,
    })
    .unwrap();
    let ground = cosine_integrals(&dome, DVec3::Z);
    let h = DVec3::new(0.06, 0.06, 0.3);
    for tolerance in [
        0.0,
        relight::bake::BakeSpec::default()
            .bounce_settings()
            .tolerance,
    ] {
        let settings = BounceSettings {
            bounces: 1,
            samples: 256,
            batch: 16,
            tolerance,
            secondary_strata: 2,
        };
        let faces = [DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y];
        let (mut baked, mut exact) = (0.0f64, 0.0f64);
        let mut relative = Vec::new();
        for k in 0..48u32 {
            let angle = f64::from(k) * std::f64::consts::TAU / 48.0 * 7.0;
            let gap = 0.01 + 0.29 * f64::from(k % 12) / 11.0;
            let dir = DVec3::new(angle.cos(), angle.sin(), 0.0);
            // Out of the post's footprint along `dir` by `gap` past its boundary.
            let exit = (0.06 / dir.x.abs().max(1e-9)).min(0.06 / dir.y.abs().max(1e-9));
            let at = dir * (exit + gap);
            let p = ground_point(at.x as f32, at.y as f32);
            let q = p.position.as_dvec3();
            let want: f64 = faces
                .iter()
                .filter(|n| (q - **n * h.dot(n.abs())).dot(**n) > 0.0)
                .map(|&n| {
                    let c = DVec3::new(0.0, 0.0, 0.3) + n * h.dot(n.abs());
                    let u = DVec3::Z.cross(n) * h.dot(DVec3::Z.cross(n).abs());
                    face_form_factor(q, c, u, DVec3::Z * h.z, n)
                })
                .sum::<f64>()
                * 0.25;
            let direct =
                point_transport(&scene, &dome, &ground, &p, (4, None), 7, u64::from(k), None);
            let t = bounced_transport(
                &scene,
                &dome,
                &ground,
                &p,
                &direct,
                settings,
                7,
                u64::from(k),
                true,
            );
            let got: f64 = (0..dome.len())
                .map(|i| f64::from(t.without_object[3 * i + 1] - direct.without_object[i]))
                .sum();
            baked += got;
            exact += want;
            relative.push((got - want) / want);
        }
        let rms = (relative.iter().map(|r| r * r).sum::<f64>() / relative.len() as f64).sqrt();
        eprintln!(
            "post's bounced light on 48 ground points, tolerance {tolerance}: baked / form factor \
         {:.4}, per point RMS {:.2} %",
            baked / exact,
            100.0 * rms
        );
        // Measured, every path (tolerance 0) / the bake's stopping rule (its default tolerance):
        // the sum 1.006× / 1.001× the form factors', per point RMS 9.0 % / 12.8 %; with the paths
        // drawn only towards the object's cones and cosine-weighted (before), 1.006× / 1.020× and
        // 16.0 % / 46.8 %: the post is a small solid angle that few cosine paths meet, so its light
        // came from a handful of them. With the stopping rule judging `D` alone (before `Tˢ` was
        // held to it too: the post's light is in both worlds, so `D` never saw its noise)
        // 1.015× and 27.4 %. Bounds: the sum within 2 % (the estimator is unbiased; a wrong
        // albedo factor or a missing face is 25–50 % off), the RMS within 1.33× the measured
        // (12 % / 17 %), which the paths and the rule of before fail.
        let (sum_bound, rms_bound) = if tolerance == 0.0 {
            (0.02, 0.12)
        } else {
            (0.02, 0.17)
        };
        assert!(
            (baked / exact - 1.0).abs() < sum_bound,
            "tolerance {tolerance}: {}",
            baked / exact
        );
        assert!(rms < rms_bound, "tolerance {tolerance}: RMS {rms}");
    }
}

#[test]
fn the_truth_renderers_path_tracer_matches_the_walls_closed_form() {
    let scene = wall_scene();
    let grid = Dome::new(DomeSpec {
        cells: 100,
        domain: Domain::UpperHemisphere,
    })
    .unwrap();
    let env = CellsEnv::new(grid, vec![Vec3::ONE; 100]);
    let q = Quadrature::new(&env, Domain::UpperHemisphere, 4096).unwrap();
    for bounces in [1, 2] {
        let b = TruthBounces {
            bounces,
            paths: 256,
            seed: 3,
            vertex: &q,
        };
        let pts = points();
        // The bounced light alone: the direct sum is the quadrature's (its cell centres put 0.505
        // of the sky beside a wall through the zenith, 1 % over the half it is).
        let mut mean = DVec3::ZERO;
        for (k, p) in pts.iter().enumerate() {
            mean += b.indirect(&scene, p, true, k as u64) / pts.len() as f64;
        }
        let want = closed_form(bounces);
        for c in 0..3 {
            let err = (mean[c] - (want[c] - 0.5)).abs();
            eprintln!(
                "truth, {bounces} bounces, channel {c}: {:.4} vs {:.4} (err {err:.4})",
                mean[c],
                want[c] - 0.5
            );
            // Measured within 0.002 (1 and 2 bounces); bound 3× that, under the 0.025 a missing
            // second bounce leaves in green.
            assert!(
                err < 0.006,
                "{bounces} bounces, channel {c}: {:.4} vs {:.4}",
                mean[c],
                want[c] - 0.5
            );
        }
    }
}

/// The small demo baked with one bounce, once for the tests that share it.
fn bounce_bundle() -> &'static relight::bundle::Bundle {
    static BUNDLE: std::sync::OnceLock<(tempfile::TempDir, relight::bundle::Bundle)> =
        std::sync::OnceLock::new();
    &BUNDLE
        .get_or_init(|| {
            let text = common::Fixture::small_demo()
                .add("bake.bounces", 1)
                .add("bake.bounce_samples", 32)
                .text();
            let p = relight::config::Pipeline::from_str(&text, std::path::Path::new("bounce.toml"))
                .expect("pipeline");
            let dir = tempfile::tempdir().unwrap();
            let b = common::baked(&p, dir.path(), "bounce.bundle");
            (dir, b)
        })
        .1
}

#[test]
fn an_rgb_bundle_blends_as_its_reference_and_brightens_the_floor_by_the_ring() {
    let b = bounce_bundle();
    assert_eq!(b.channels(), 3);
    assert_eq!(b.planes(), 3 * b.sources());
    // A warm sky: every cell a different colour, so a channel mix-up shows.
    let r: Vec<Vec3> = (0..b.sources())
        .map(|i| Vec3::new(1.0 + (i % 7) as f32 * 0.1, 0.8, 0.5 + (i % 3) as f32 * 0.2))
        .collect();
    let kept: Vec<u32> = (0..b.sources() as u32).collect();
    let mut sums = BlendSums::default();
    tiled::blend_into(b, &r, &kept, &mut sums);
    for (set, got) in [
        (PlaneSet::Object, &sums.object),
        (PlaneSet::Unshadowed, &sums.unshadowed),
        (PlaneSet::Shadow, &sums.shadow),
    ] {
        let want = reference::weighted_sum(b, set, &r);
        let scale = want
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0, f64::max);
        for (g, w) in got.iter().zip(&want) {
            for c in 0..3 {
                // f32 accumulation of 400 f16 planes: relative 1e-5 of the largest sum.
                assert!(
                    (f64::from(g[c]) - w[c]).abs() <= 1e-5 * scale,
                    "{set:?}: {g:?} vs {w}"
                );
            }
        }
    }
    // Under a sun (one bright cell at 40° elevation over a dim sky) the object reflects sunlight
    // onto the floor beside it: there D < 0 and the ratio exceeds 1, more in red next to the
    // red ring. (Under a uniform sky nothing brightens: the object is darker than the sky it hides.)
    let sun = b
        .dome()
        .partition()
        .cell_of(DVec3::new(0.5 * 0.766, -0.866 * 0.766, 0.643).normalize())
        .expect("the sun's cell");
    let r: Vec<Vec3> = (0..b.sources())
        .map(|i| {
            if i == sun as usize {
                Vec3::splat(200.0)
            } else {
                Vec3::splat(0.2)
            }
        })
        .collect();
    tiled::blend_into(b, &r, &kept, &mut sums);
    let gains: Vec<f32> = (0..sums.shadow.len())
        .map(|k| 1.0 - sums.shadow[k][0] / sums.unshadowed[k][0])
        .collect();
    eprintln!(
        "influence {} object {}; red gain max {:?} min {:?}; above 1.01: {}",
        sums.shadow.len(),
        sums.object.len(),
        gains.iter().cloned().fold(f32::MIN, f32::max),
        gains.iter().cloned().fold(f32::MAX, f32::min),
        gains.iter().filter(|&&g| g > 1.01).count()
    );
    let brighter: Vec<usize> = (0..sums.shadow.len())
        .filter(|&k| sums.shadow[k][0] < -0.01 * sums.unshadowed[k][0])
        .collect();
    assert!(
        brighter.len() > 20,
        "{} pixels brightened by over 1 % in red",
        brighter.len()
    );
    let red_over_blue = brighter
        .iter()
        .filter(|&&k| {
            let g = |c: usize| -sums.shadow[k][c] / sums.unshadowed[k][c];
            g(0) > g(2)
        })
        .count();
    assert!(
        red_over_blue * 2 > brighter.len(),
        "red brightened more than blue at {red_over_blue} of {}",
        brighter.len()
    );
    // The composite carries the ratio > 1 to the output bytes.
    let (w, h) = (b.header().width, b.header().height);
    let camera = vec![100u8; 3 * (w * h) as usize];
    let mut out = Vec::new();
    Compositor::default()
        .composite(b, &sums, &camera, w, h, &mut out)
        .unwrap();
    let raised = out.iter().filter(|&&v| v > 100).count();
    assert!(raised > 20, "{raised} bytes brighter than the camera's");
}

#[test]
fn a_bounce_bundle_stays_finite_at_the_extremes() {
    let b = bounce_bundle();
    let (w, h) = (b.header().width, b.header().height);
    let camera: Vec<u8> = (0..3 * (w * h) as usize).map(|i| (i % 256) as u8).collect();
    let kept: Vec<u32> = (0..b.sources() as u32).collect();
    let composite = |weight: f32| {
        let r = vec![Vec3::splat(weight); b.sources()];
        let mut sums = BlendSums::default();
        tiled::blend_into(b, &r, &kept, &mut sums);
        let mut out = Vec::new();
        Compositor::default()
            .composite(b, &sums, &camera, w, h, &mut out)
            .unwrap();
        out
    };
    let region = b.region();
    let floor = |out: &[u8]| -> Vec<u8> {
        region
            .influence
            .pixels
            .iter()
            .flat_map(|&p| out[3 * p as usize..3 * p as usize + 3].to_vec())
            .collect()
    };
    let object = |out: &[u8]| -> Vec<u8> {
        region
            .object
            .pixels
            .iter()
            .flat_map(|&p| out[3 * p as usize..3 * p as usize + 3].to_vec())
            .collect()
    };
    let camera_floor = floor(&camera);
    // A black sky, and one whose sums fall under the tiny-denominator guard: the camera's floor.
    for weight in [0.0f32, 1e-38] {
        let out = composite(weight);
        assert_eq!(
            floor(&out),
            camera_floor,
            "weight {weight}: the floor changed"
        );
    }
    assert!(
        object(&composite(0.0)).iter().all(|&v| v == 0),
        "black sky: the object is black"
    );
    // A huge sky: the ratio does not depend on the light's scale (the floor as under weight 1,
    // within the gain's rounding), and the object saturates.
    let (one, huge) = (composite(1.0), composite(1e30));
    let worst = floor(&one)
        .iter()
        .zip(floor(&huge))
        .map(|(a, b)| a.abs_diff(b))
        .max();
    assert!(
        worst <= Some(1),
        "weight 1e30: floor {worst:?} codes from weight 1's"
    );
    assert!(
        object(&huge).iter().all(|&v| v == 255),
        "weight 1e30: the object saturates"
    );
    // Sums that overflow to infinity: the floor is kept, the object saturates or goes black.
    let inf = composite(f32::MAX);
    assert_eq!(
        floor(&inf),
        camera_floor,
        "overflowing sums changed the floor"
    );
    // The object: saturated where its sum is still finite, black where it overflowed.
    assert!(
        object(&inf).iter().all(|&v| v == 0 || v == 255),
        "overflowing sums: an object byte neither saturated nor black"
    );
}

/// Linearity with interreflection: under light that is constant over each cell, the one-bounce
/// bundle's blend is what the truth renderer's independent path tracer gives with one bounce, up
/// to the two estimators' noise; the direct-only bundle misses the bounced light by far more.
#[test]
fn under_cell_light_the_bounce_bundle_matches_the_path_traced_truth() {
    let b1 = bounce_bundle();
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let b0 = common::baked(&p, dir.path(), "direct.bundle");
    // An overcast-like sky brighter at the zenith, with a warm tint towards one side.
    let r: Vec<Vec3> = p
        .dome
        .cells()
        .iter()
        .map(|c| {
            let d = c.centre;
            Vec3::new(1.0 + 0.3 * d.x, 1.0, 1.0 - 0.3 * d.x) * (0.4 + 0.6 * d.z)
        })
        .collect();
    let env = CellsEnv::new(p.dome.clone(), r.clone());
    let truth = common::one_bounce_truth(&p, &env, 4096);
    let score = |b: &relight::bundle::Bundle| {
        relight::eval::accuracy::accuracy(b, &common::blend_all(b, &r), &truth)
    };
    let (a0, a1) = (score(&b0), score(b1));
    eprintln!("direct only: {a0:?}\none bounce: {a1:?}");
    // Measured: object 16.2 % → 2.4 %, ratio 0.72 % → 0.42 %. The object bound 5 % is about 2× the
    // two estimators' noise (32 paths in the bake, 64 in the truth); a bake without its
    // bounce is 3× over it.
    assert!(a1.rel_rmse_object < 0.05, "{a1:?}");
    assert!(
        a0.rel_rmse_object > 3.0 * a1.rel_rmse_object,
        "{a0:?} vs {a1:?}"
    );
    assert!(a1.rel_rmse_shadow < a0.rel_rmse_shadow, "{a0:?} vs {a1:?}");
}

/// `relight bench bounces` end to end, reduced: one sky, few paths. Every row has the fields the
/// docs/interreflection.md's table reads, the crop is written, and one bounce takes most of the object's error
/// away.
#[test]
fn the_bounce_bench_runs_end_to_end() {
    use assert_cmd::Command;
    let dir = tempfile::tempdir().unwrap();
    let out = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args([
            "bench",
            "bounces",
            "--quick",
            "--sky",
            "overcast",
            "--bounces",
            "0,1",
            "--bounce-samples",
            "32",
            "--truth-paths",
            "16",
            "--truth-cells",
            "1024",
            "--repeats",
            "1",
            "--json",
            "rows.json",
        ])
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    eprintln!("{stdout}");
    let rows: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(dir.path().join("rows.json")).unwrap()).unwrap();
    // 2 bundles × (the sky, its cell light).
    assert_eq!(rows.len(), 4, "{rows:?}");
    for r in &rows {
        for f in [
            "sky",
            "light",
            "bounces",
            "bounce_samples",
            "rel_rmse_object",
            "rel_rmse_shadow",
            "bake_seconds",
            "bundle_bytes",
            "blend_ms",
            "bake_noise_object",
        ] {
            assert!(r.get(f).is_some(), "{f} missing in {r}");
        }
    }
    let object = |b: u64| {
        rows.iter()
            .find(|r| r["bounces"] == b && r["light"] == "cells")
            .and_then(|r| r["rel_rmse_object"].as_f64())
            .unwrap()
    };
    // Measured 17 % → 3 % (overcast); even with 16 truth paths a pixel a 3× fall holds.
    assert!(
        object(0) > 3.0 * object(1),
        "{} vs {}",
        object(0),
        object(1)
    );
    assert!(dir.path().join("out/bounces/ring.png").exists());
}

/// The stopping rule of the bounces spends its paths where the estimate is noisy: most of the
/// floor stops after two batches, the object (lit by the floor, all of it noisy) runs longer
/// (the docs/interreflection.md's figures: `cargo test --release --test bounce stopping -- --nocapture`).
#[test]
fn the_stopping_rule_stops_early_on_the_far_floor() {
    use glam::DVec2;
    let p = common::small_demo();
    let ground = cosine_integrals(&p.dome, DVec3::Z);
    let settings = relight::bake::BakeSpec {
        bounces: 1,
        ..p.file.bake.clone()
    }
    .bounce_settings();
    let (w, h) = p.camera.size();
    let origin = p.camera.position.as_vec3();
    let (mut floor, mut early, mut object, mut object_paths) = (0u32, 0u32, 0u32, 0u64);
    for y in (0..h).step_by(6) {
        for x in (0..w).step_by(6) {
            let c = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
            let Some(hit) = p
                .camera
                .ray(c)
                .and_then(|d| p.scene.intersect(origin, d, true))
            else {
                continue;
            };
            let on_object = matches!(hit.kind, SurfaceKind::Object(_));
            let pixel = u64::from(y * w + x);
            let t = point_transport(&p.scene, &p.dome, &ground, &hit, (4, None), 1, pixel, None);
            let b = bounced_transport(
                &p.scene, &p.dome, &ground, &hit, &t, settings, 1, pixel, !on_object,
            );
            if on_object {
                object += 1;
                object_paths += u64::from(b.paths);
            } else {
                floor += 1;
                early += u32::from(b.paths == 2 * settings.batch);
            }
        }
    }
    let share = f64::from(early) / f64::from(floor);
    let mean_object = object_paths as f64 / f64::from(object);
    eprintln!(
        "{:.0} % of {floor} floor points stop at {} paths; the object's {object} average {mean_object:.0}",
        100.0 * share,
        2 * settings.batch
    );
    // Measured 68 % and 245 of 256: bounds with room either way, which a rule that never stops
    // early (0 %) or stops everything at two batches (object 32) fails.
    assert!(share > 0.5, "{share}");
    assert!(
        mean_object > 4.0 * f64::from(2 * settings.batch),
        "{mean_object}"
    );
}

/// The sun as its own source with interreflection (`[run] sun` over a bounce bundle): the cells
/// take the sky without the sun, the disk its direct light traced and its bounced light from the
/// frames of the cells under it ([`relight::sun::SunBounce`]). Against the truth renderer's path
/// tracer with one bounce under the same sunny sky, the disk's bounced light must take most of
/// the object's error away (the sunlit floor lights the stool from below), and must not make the
/// shadow ratio worse.
#[test]
fn under_the_sun_the_disk_brings_its_bounced_light() {
    use relight::env::{ProceduralSky, WithoutDisks};
    use relight::sun::SunFrames;
    let b = bounce_bundle();
    let p = common::small_demo();
    let sky = ProceduralSky::parse("sunny:40:60").unwrap();
    let sun = sky.sun.unwrap();
    let r = relight::eval::bounces::cell_radiance(&WithoutDisks(&sky), b.dome());
    let truth = common::one_bounce_truth(&p, &sky, 16_384);
    let frames = SunFrames::render(&p.camera, &p.scene, b, &sun, 16);
    assert!(
        frames.bounced.is_some(),
        "a bounce bundle's disk has bounced light"
    );
    let direct_only = SunFrames {
        bounced: None,
        ..frames.clone()
    };
    let score = |f: &SunFrames| {
        let mut sums = common::blend_all(b, &r);
        f.add_to(sun.radiance.as_vec3(), &mut sums);
        relight::eval::accuracy::accuracy(b, &sums, &truth)
    };
    let (without, with) = (score(&direct_only), score(&frames));
    eprintln!("the disk's direct light only: {without:?}\nwith its bounced light: {with:?}");
    // Measured: object 14.0 % → 3.67 %, shadow ratio 1.00 % → 0.76 %. The object bound 6 % is
    // 1.6× the measured value (the two estimators' noise: 32 paths in the bake, 64 in the truth,
    // as in the cell-light test above); without its bounced light the disk is 3.8× over it, and
    // a bound of half that gain fails a disk whose bounced light is wrong by a factor of two.
    assert!(with.rel_rmse_object < 0.06, "{with:?}");
    assert!(
        with.rel_rmse_object < 0.5 * without.rel_rmse_object,
        "{without:?} vs {with:?}"
    );
    assert!(
        with.rel_rmse_shadow < without.rel_rmse_shadow,
        "{without:?} vs {with:?}"
    );
}

/// `[run] sun` over a bounce bundle from the command line (it was refused before the disk had
/// bounced light of its own): the run bakes the bundle, finds the sun, traces its frames with
/// their bounced light, and every frame comes out.
#[test]
fn relight_run_with_the_sun_over_a_bounce_bundle() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::Fixture::small_demo()
        .add("bake.bounces", 1)
        .add("bake.bounce_samples", 16)
        .add_toml("run.sun", "{ side = 8 }")
        .set("run.day_period_s", 600.0)
        .text();
    std::fs::write(dir.path().join("sun.toml"), text).unwrap();
    let report = dir.path().join("run.json");
    let out = assert_cmd::Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args(["run", "sun.toml", "--policy", "lossless", "--frames", "12"])
        .args(["--report", report.to_str().unwrap()])
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    eprintln!("{stderr}");
    assert!(r["sun_traces"].as_u64().unwrap() >= 1, "{r}");
    assert!(r["sun_sources_mean"].as_f64().unwrap() > 0.3, "{r}");
}
