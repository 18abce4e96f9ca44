//! `relight bench trade`: the speed/accuracy table of light models on one run.

use super::bake::cached_bundle;
use super::progress;
use anyhow::Context;
use relight::bundle::Bundle;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::demo::{DEMO_PIPELINE, small_demo_text};
use relight::env::{Environment, open_environment};
use relight::eval::synth::{bracketed_hdr, render_probe};
use relight::eval::trade::variants::{bench_regions, strata_for, uniform_cells, variant};
use relight::eval::trade::{Bundles, LightModel, Row, Sky, Trade, plot, write_csv};
use relight::eval::truth::{Quadrature, render_with};
use std::path::{Path, PathBuf};

/// What `relight bench trade` was asked (its command line).
#[derive(Debug, clap::Args)]
pub struct TradeArgs {
    /// Pipeline file to measure. Default: the embedded demo (160x120 with --quick).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Skies: procedural names (sunny[:ELEV[:AZ]], sunset[:AZ], overcast, room[:AZ]) or .exr
    /// files; repeat the flag for several.
    #[arg(long = "sky", default_values_t = ["sunny:40:60".to_string(), "overcast".to_string(), "room".to_string()])]
    pub skies: Vec<String>,
    /// Also run every lat-long HDR .exr file in this directory (an EXR's `chromaticities` are
    /// honoured: converted to linear Rec. 709 / sRGB primaries with a D65 white on load).
    #[arg(long = "env", value_name = "DIR")]
    pub env_dir: Option<PathBuf>,
    /// Output directory for trade.csv and trade.svg.
    #[arg(long, default_value = "out/trade")]
    pub out: PathBuf,
    /// Also write the rows as a JSON list of objects.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// A reduced set on the 160x120 demo that finishes within a minute.
    #[arg(long)]
    pub quick: bool,
    /// Timing repeats per method (the median is reported).
    #[arg(long, default_value_t = 7)]
    pub repeats: usize,
    /// Quadrature cells of the truth renderer's sky (the sun and lamps are integrated apart).
    #[arg(long, default_value_t = 16_384, value_parser = super::check::at_least_one_u32)]
    pub truth_cells: u32,
}

/// The skies to run: the named ones, then every .exr in `env_dir` (sorted by name). Shared by the
/// `bench trade` and `bench shadows` flags `--sky` and `--env`.
pub(super) fn open_skies(
    names: &[String],
    env_dir: Option<&Path>,
) -> anyhow::Result<Vec<(String, Box<dyn Environment>)>> {
    let mut out = Vec::new();
    for name in names {
        out.push((name.clone(), open_environment(name)?));
    }
    if let Some(dir) = env_dir {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading --env directory {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("exr")))
            .collect();
        files.sort();
        if files.is_empty() {
            anyhow::bail!(
                "--env {}: no .exr files there (expected lat-long HDR environment maps)",
                dir.display()
            );
        }
        for f in files {
            let name = f
                .file_stem()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned();
            let env = open_environment(&f.display().to_string())?;
            out.push((name, env));
        }
    }
    if out.is_empty() {
        anyhow::bail!("no skies to run: give --sky NAME or --env DIR");
    }
    Ok(out)
}

/// Run the bench.
pub fn run(args: &TradeArgs) -> anyhow::Result<Vec<Row>> {
    // Every sky is opened first: a wrong name or file fails before minutes of baking.
    super::check::outputs(args.json.as_deref(), Some(&args.out))?;
    let skies = open_skies(&args.skies, args.env_dir.as_deref())?;
    let (text, path) = match &args.pipeline {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.clone(),
        ),
        None if args.quick => (small_demo_text(), PathBuf::from("pipelines/demo.toml")),
        None => (
            DEMO_PIPELINE.to_string(),
            PathBuf::from("pipelines/demo.toml"),
        ),
    };
    let base = Pipeline::from_str(&text, &path)?;
    let methods = if args.quick {
        LightModel::quick_set()
    } else {
        LightModel::full_set()
    };
    let bundles = bundles(&text, &path, &base, &methods, args.quick)?;
    print_bundles(&bundles.nested, bundles.regions.as_ref());
    let probe = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml"))?;
    let trade = Trade::new(&bundles, &probe, args.repeats)
        .with_sun(&base.camera, &base.scene)
        .with_harmonics(&methods, |band| {
            eprintln!("harmonics: projecting the 400-cell bundle on band {band}")
        });
    let mut rows = Vec::new();
    for (k, (name, env)) in skies.into_iter().enumerate() {
        let sky = sky(
            &base,
            &probe,
            &name,
            env.as_ref(),
            args.truth_cells,
            k as u64,
        )?;
        print_sightings(&trade, &sky, env.as_ref());
        let bar = progress::count(&name, methods.len() as u64, "methods");
        let sky_rows = trade.run(&sky, &methods, |_| bar.inc(1))?;
        bar.finish_and_clear();
        print_table(&sky_rows);
        rows.extend(sky_rows);
    }
    print_summary(&rows);
    write_rows(args, &rows)?;
    Ok(rows)
}

/// Every bundle `methods` measure, from the cache or baked: the uniform domes, the nested one
/// (100 coarse cells split 8 × 8 = 6400 fine; 4 × 4 = 1600 for `quick`), and the nested one with
/// its fine level only where it can matter (when a method needs it).
fn bundles(
    text: &str,
    path: &Path,
    base: &Pipeline,
    methods: &[LightModel],
    quick: bool,
) -> anyhow::Result<Bundles> {
    let (base_cells, base_strata) = (base.file.dome.cells, base.file.bake.strata);
    let mut uniform = Vec::new();
    for n in uniform_cells(methods) {
        let p = variant(text, path, n, strata_for(base_strata, base_cells, n), None)?;
        eprintln!("uniform dome of {n} cells:");
        uniform.push((n, cached_bundle(&p, &p.cache_path())?));
    }
    let split = if quick { 4 } else { 8 };
    let fine = 100 * split * split;
    let nested_variant = || {
        variant(
            text,
            path,
            100,
            strata_for(base_strata, base_cells, fine),
            Some(split),
        )
    };
    let nested_p = nested_variant()?;
    eprintln!("nested dome of 100 coarse cells, {fine} fine:");
    let nested = cached_bundle(&nested_p, &nested_p.cache_path())?;
    let regions = if methods
        .iter()
        .any(|m| matches!(m, LightModel::CutRegions(_)))
    {
        let mut p = nested_variant()?;
        p.file.bake.fine_where = bench_regions();
        eprintln!("nested dome, fine level only on the sun's path and toward the room's lamps:");
        Some(cached_bundle(&p, &p.cache_path())?)
    } else {
        None
    };
    Ok(Bundles {
        uniform,
        nested,
        regions,
    })
}

/// The truth and the probe of one sky (the `k`th: its probe's noise seed).
fn sky(
    base: &Pipeline,
    probe: &relight::calib::ProbeCalib,
    name: &str,
    env: &dyn Environment,
    truth_cells: u32,
    k: u64,
) -> anyhow::Result<Sky> {
    let q = Quadrature::new(env, base.dome.spec().domain, truth_cells)?;
    let bar = progress::rows(&format!("truth {name}"), u64::from(base.camera.size().1));
    let truth = render_with(&base.camera, &base.scene, &q, &|n| bar.set_position(n));
    bar.finish_and_clear();
    // The probe's longest exposure saturates at the camera's white, as in the demo.
    let white = 1.1 * relight::eval::world::percentile_green(&truth.without_object, 0.99);
    let hdr = bracketed_hdr(&render_probe(env, probe, 2), white, 0.004, k);
    Ok(Sky {
        name: name.to_string(),
        truth,
        probe: hdr,
        white,
    })
}

/// The sources the sun stage finds in the sky's probe, each against the nearest of the sky's own
/// disks (a procedural sun or lamp).
fn print_sightings(trade: &Trade<'_>, sky: &Sky, env: &dyn Environment) {
    for g in trade.sightings(sky) {
        let truth = env.disks().into_iter().min_by(|a, b| {
            a.direction
                .angle_between(g.sun.direction)
                .total_cmp(&b.direction.angle_between(g.sun.direction))
        });
        let off = truth.map_or(String::new(), |t| {
            format!(
                "; the sky's nearest: {:.3}° away, radius {:.3}°, radiance {:.4} of it",
                t.direction.angle_between(g.sun.direction).to_degrees(),
                t.radius.to_degrees(),
                g.sun.radiance.y / t.radiance.y
            )
        });
        eprintln!(
            "{}: source found in the probe, {} pixels, radius {:.3}°{off}",
            sky.name,
            g.pixels.len(),
            g.sun.radius.to_degrees()
        );
    }
}

/// trade.csv, trade.svg and (with `--json`) the JSON rows.
fn write_rows(args: &TradeArgs, rows: &[Row]) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let csv_path = args.out.join("trade.csv");
    let file = std::fs::File::create(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    write_csv(file, rows).with_context(|| format!("writing {}", csv_path.display()))?;
    let svg_path = args.out.join("trade.svg");
    plot::write_svg(&svg_path, rows)?;
    if let Some(j) = &args.json {
        super::check::write_json(j, rows)?;
    }
    eprintln!(
        "wrote {} and {}{}",
        csv_path.display(),
        svg_path.display(),
        args.json
            .as_ref()
            .map(|j| format!(" and {}", j.display()))
            .unwrap_or_default()
    );
    Ok(())
}

/// What keeping the fine level only where it can matter saves: bytes and bake time.
fn print_bundles(full: &Bundle, regions: Option<&Bundle>) {
    let row = |name: &str, b: &Bundle| {
        let nd = b.nested().expect("nested");
        println!(
            "{name:<32} {:>4} of {:>3} coarse cells refined, {:>8.1} MB, bake {:>6.1} s, {:>12} shadow rays",
            nd.refined_count(),
            nd.coarse().len(),
            b.bytes() as f64 / 1e6,
            b.header().bake_seconds,
            b.meta().rays
        );
    };
    row("nested, fine level everywhere:", full);
    if let Some(r) = regions {
        row("nested, fine level on sun path + lamps:", r);
        println!(
            "fine level only where it can matter: {:.1}x fewer bytes, {:.1}x faster bake",
            full.bytes() as f64 / r.bytes() as f64,
            full.header().bake_seconds / r.header().bake_seconds.max(1e-9)
        );
    }
    println!();
}

fn print_table(rows: &[Row]) {
    println!(
        "{:<14} {:<13} {:>8} {:>7} {:>9} {:>10} {:>9} {:>9} {:>9} {:>9} {:>9} {:>11} {:>11}",
        "sky",
        "method",
        "param",
        "frames",
        "ms",
        "MB read",
        "object %",
        "shadow %",
        "max err",
        "bound %",
        "L1 %",
        "flicker s %",
        "flicker o %"
    );
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.3}", 100.0 * x));
    for r in rows {
        println!(
            "{:<14} {:<13} {:>8} {:>7} {:>9.3} {:>10.2} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>9} {:>11.3} {:>11.3}",
            r.sky,
            r.method,
            format!("{}", r.parameter),
            r.frames,
            r.ms,
            r.bytes as f64 / 1e6,
            100.0 * r.rel_rmse_object,
            100.0 * r.rel_rmse_shadow,
            r.max_shadow_error,
            pct(r.declared_error),
            pct(r.measured_l1),
            r.flicker_shadow_pct,
            r.flicker_object_pct,
        );
    }
    println!();
}

/// The figures the adaptive cut is judged by, per sky: the 400-frame cut against uniform 400 and
/// uniform 6400 (error), and against uniform 400 (time), all from this run.
fn print_summary(rows: &[Row]) {
    let mut skies: Vec<&str> = Vec::new();
    for r in rows {
        if !skies.contains(&r.sky.as_str()) {
            skies.push(&r.sky);
        }
    }
    let find = |sky: &str, method: &str, p: f64| {
        rows.iter()
            .find(|r| r.sky == sky && r.method == method && r.parameter == p)
    };
    for sky in skies {
        let (Some(c), Some(u4)) = (find(sky, "cut", 400.0), find(sky, "uniform", 400.0)) else {
            continue;
        };
        let fine = find(sky, "uniform", 6400.0);
        println!(
            "{sky}: cut@400 shadow {:.2} % vs uniform 400 {:.2} % ({:.2}x better){}; object {:.2} % vs {:.2} %{}; time {:.2}x uniform 400",
            100.0 * c.rel_rmse_shadow,
            100.0 * u4.rel_rmse_shadow,
            u4.rel_rmse_shadow / c.rel_rmse_shadow.max(1e-12),
            fine.map(|f| format!(
                ", uniform 6400 {:.2} % (cut/6400 = {:.2})",
                100.0 * f.rel_rmse_shadow,
                c.rel_rmse_shadow / f.rel_rmse_shadow.max(1e-12)
            ))
            .unwrap_or_default(),
            100.0 * c.rel_rmse_object,
            100.0 * u4.rel_rmse_object,
            fine.map(|f| format!(", 6400 {:.2} %", 100.0 * f.rel_rmse_object))
                .unwrap_or_default(),
            c.ms / u4.ms.max(1e-12),
        );
    }
    let broken: Vec<&Row> = rows.iter().filter(|r| !r.bound_held(1e-3)).collect();
    if broken.is_empty() {
        println!("every declared error bound held (measured relative L1 <= declared + 1e-3)");
    } else {
        for r in broken {
            println!(
                "BOUND EXCEEDED: {} {} {}: measured {:.4} > declared {:.4}",
                r.sky,
                r.method,
                r.parameter,
                r.measured_l1.unwrap_or(0.0),
                r.declared_error.unwrap_or(0.0)
            );
        }
    }
}
