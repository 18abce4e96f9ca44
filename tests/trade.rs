//! `relight bench trade --quick` as a user runs it: the table, CSV, JSON and plot, and what the
//! numbers must say.

use assert_cmd::Command;
use relight::image_io::write_exr_layers;

type Rows = Vec<serde_json::Value>;

fn find<'a>(rows: &'a Rows, sky: &str, method: &str, parameter: f64) -> &'a serde_json::Value {
    rows.iter()
        .find(|r| r["sky"] == sky && r["method"] == method && r["parameter"] == parameter)
        .unwrap_or_else(|| panic!("no row {sky} {method} {parameter}"))
}

fn shadow(r: &serde_json::Value) -> f64 {
    r["rel_rmse_shadow"].as_f64().unwrap()
}

#[test]
fn the_quick_trade_writes_every_output_and_the_cut_beats_uniform_400() {
    let dir = tempfile::tempdir().unwrap();
    // A lat-long HDR for --env: a dim sky with a bright 2x2-texel "sun" at 34° elevation.
    let envs = dir.path().join("envs");
    std::fs::create_dir(&envs).unwrap();
    let (w, h) = (128usize, 64usize);
    let mut px = vec![[0.3f32, 0.35, 0.45]; w * h];
    for (y, x) in [(20, 40), (20, 41), (21, 40), (21, 41)] {
        px[y * w + x] = [900.0, 850.0, 800.0];
    }
    write_exr_layers(&envs.join("blob.exr"), w as u32, h as u32, &[("rgb", &px)]).unwrap();
    // Bundles bake into the temporary directory's out/bundles: a fresh machine's first run.
    let out = Command::cargo_bin("relight")
        .unwrap()
        .current_dir(dir.path())
        .args([
            "bench",
            "trade",
            "--quick",
            "--repeats",
            "3",
            "--json",
            "rows.json",
        ])
        .args(["--env", envs.to_str().unwrap()])
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    eprintln!("{stdout}");
    assert!(
        stdout.contains("shadow %") && stdout.contains("object %"),
        "{stdout}"
    );
    assert!(
        stdout.contains("every declared error bound held"),
        "{stdout}"
    );

    let rows: Rows =
        serde_json::from_slice(&std::fs::read(dir.path().join("rows.json")).unwrap()).unwrap();
    let skies = ["sunny:40:60", "overcast", "room", "blob"];
    // The fields issue 5 names, in the JSON rows and as CSV columns.
    let required = [
        "sky",
        "method",
        "frames",
        "ms",
        "bytes",
        "rel_rmse_object",
        "rel_rmse_shadow",
    ];
    for key in required {
        assert!(rows.iter().all(|r| !r[key].is_null()), "{key} missing");
    }
    for sky in skies {
        let n = rows.iter().filter(|r| r["sky"] == sky).count();
        assert_eq!(
            n,
            relight::eval::trade::LightModel::quick_set().len(),
            "{sky}: one row per quick method"
        );
    }
    for family in [
        "uniform",
        "threshold",
        "error-budget",
        "ambient",
        "cut",
        "cut-error",
        "cut-regions",
        "sun",
        "cut+sun",
        "harmonics",
    ] {
        assert!(rows.iter().any(|r| r["method"] == family), "{family}");
    }
    // Harmonic images (issue 14): B² frames an update, and more bands model a smooth sky better
    // (measured 2.4 % at band 4, 1.3 % at band 8 under overcast: the bench harmonics table's
    // cell projection, which these frames equal).
    let (h4, h8) = (
        find(&rows, "overcast", "harmonics", 4.0),
        find(&rows, "overcast", "harmonics", 8.0),
    );
    assert_eq!(h8["frames"], 64);
    let e = |r: &serde_json::Value| r["rel_rmse_object"].as_f64().unwrap();
    assert!(e(h8) < 0.8 * e(h4), "{h4} {h8}");
    assert!(
        rows.iter().all(|r| r["bounces"] == 0),
        "a bounces field in every row"
    );
    // Flicker (issue 16) in every row: the probe's sensor noise moves every method's light, so
    // the object's is above 0, and a method that flickered by percents would be broken.
    for r in &rows {
        let (s, o) = (
            r["flicker_shadow_pct"].as_f64().unwrap(),
            r["flicker_object_pct"].as_f64().unwrap(),
        );
        assert!((0.0..5.0).contains(&s) && o > 0.0 && o < 5.0, "{r}");
    }
    // Every declared bound held (f16 storage: 1e-3 slack).
    for r in &rows {
        if let (Some(d), Some(m)) = (r["declared_error"].as_f64(), r["measured_l1"].as_f64()) {
            assert!(m <= d + 1e-3, "{r}");
        }
        assert!(r["ms"].as_f64().unwrap() > 0.0 && r["bytes"].as_u64().unwrap() > 0);
    }

    let csv = std::fs::read_to_string(dir.path().join("out/trade/trade.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in required {
        assert!(header.split(',').any(|c| c == col), "{header}");
    }
    assert_eq!(csv.lines().count(), rows.len() + 1);
    let svg = std::fs::read_to_string(dir.path().join("out/trade/trade.svg")).unwrap();
    for text in [
        "ms per lighting update",
        "relative RMSE (%)",
        "Pareto front",
        "error-budget",
        "cut-regions",
        "cut+sun",
        "sky room",
    ] {
        assert!(svg.contains(text), "plot lacks {text:?}");
    }

    // Under small bright sources, finer domes throw sharper shadows, and the cut at 400 frames
    // (100 coarse + 300 of 1600 fine cells here) clearly beats uniform 400 — measured 0.43x (room)
    // and 0.71x (sunny) of its error; the bounds below leave room for bake noise.
    for sky in ["sunny:40:60", "room"] {
        let (u100, u400, u1600) = (
            shadow(find(&rows, sky, "uniform", 100.0)),
            shadow(find(&rows, sky, "uniform", 400.0)),
            shadow(find(&rows, sky, "uniform", 1600.0)),
        );
        assert!(u100 > u400 && u400 > u1600, "{sky}: {u100} {u400} {u1600}");
        let c = shadow(find(&rows, sky, "cut", 400.0));
        assert!(c < 0.85 * u400, "{sky}: cut {c} vs uniform 400 {u400}");
        assert!(c < 1.2 * u1600, "{sky}: cut {c} vs its fine level {u1600}");
    }
    // The sun (and the room's two lamps) as sources of their own (issue 13): found in the probe,
    // traced as disks. Goals: shadow error <= 2 % under sunny:40:60, <= 1 % under room; measured
    // 0.36 % and 0.56 % (cut 400: 9.6 % and 3.4 %). The bounds are the goals, and at least 4x
    // better than the cut at 400 frames.
    for (sky, suns, goal) in [
        ("sunny:40:60", 1, 0.02),
        ("room", 2, 0.01),
        ("blob", 1, 0.02),
    ] {
        let c = shadow(find(&rows, sky, "cut", 400.0));
        for (method, p) in [("sun", 0.02), ("cut+sun", 200.0)] {
            let r = find(&rows, sky, method, p);
            assert_eq!(r["suns"], suns, "{sky} {method}: sources found");
            assert!(r["sun_ms"].as_f64().unwrap() > 0.0);
            let e = shadow(r);
            if sky == "blob" {
                // A 2x2-texel square, modelled as a disk: measured 0.35x the cut's error.
                assert!(e < 0.6 * c, "{sky} {method}: {e} (cut 400: {c})");
            } else {
                assert!(
                    e < goal && e < c / 4.0,
                    "{sky} {method}: {e} (cut 400: {c})"
                );
            }
        }
        let (cs, cut200) = (
            find(&rows, sky, "cut+sun", 200.0),
            find(&rows, sky, "cut", 200.0),
        );
        assert_eq!(
            cs["frames"].as_u64().unwrap(),
            cut200["frames"].as_u64().unwrap() + suns,
            "{sky}: the cut's frames and one per source"
        );
    }
    // No dominant source under overcast: the sun methods are their dome alone.
    for (method, p, base, bp) in [
        ("sun", 0.02, "error-budget", 0.02),
        ("cut+sun", 200.0, "cut", 200.0),
    ] {
        let (a, b) = (
            find(&rows, "overcast", method, p),
            find(&rows, "overcast", base, bp),
        );
        assert_eq!(a["suns"], 0);
        assert_eq!(a["rel_rmse_shadow"], b["rel_rmse_shadow"], "{method}");
    }
    // Overcast has no edges to sharpen: every uniform dome is within a fraction of a percent.
    for n in [100.0, 400.0, 1600.0] {
        assert!(shadow(find(&rows, "overcast", "uniform", n)) < 0.005);
    }
}
