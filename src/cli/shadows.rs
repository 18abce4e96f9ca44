//! `relight bench shadows`: the light recovered from shadows against the probe, on known skies.

use super::bake::cached_bundle;
use super::progress;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::config::Pipeline;
use relight::demo::{SHADOWS_PIPELINE, small_shadows_text};
use relight::eval::shadows::{ScoredSky, ShadowRow, SunRows, TruthPaths, rows};
use relight::inverse::ShadowSettings;
use relight::probe::ProbeSampler;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What `relight bench shadows` was asked.
#[derive(Debug, clap::Args)]
pub struct ShadowsArgs {
    /// Pipeline file with real occluders (`[[scene.proxy]]`). Default: the embedded
    /// pipelines/shadows.toml (160x120 with --quick).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Skies: procedural names (sunny[:ELEV[:AZ]], sunset[:AZ], overcast, room[:AZ]) or .exr files.
    #[arg(long = "sky", default_values_t = ["sunny:40:60".to_string(), "room".to_string(), "overcast".to_string()])]
    pub skies: Vec<String>,
    /// Also run every lat-long HDR .exr file in this directory (an EXR's `chromaticities` are
    /// honoured: converted to linear Rec. 709 / sRGB primaries with a D65 white on load).
    #[arg(long = "env", value_name = "DIR")]
    pub env_dir: Option<PathBuf>,
    /// Camera noise levels σ (fraction of full scale), one row each.
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.005, 0.02])]
    pub noise: Vec<f64>,
    /// The 160x120 scene: a minute or two instead of several.
    #[arg(long)]
    pub quick: bool,
    /// Write the rows as a JSON list of objects.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Quadrature cells of the truth renderer's sky.
    #[arg(long, default_value_t = 16_384, value_parser = super::check::at_least_one_u32)]
    pub truth_cells: u32,
    /// Pixels the light is solved from.
    #[arg(long, default_value_t = ShadowSettings::default().max_pixels)]
    pub pixels: usize,
    /// A fixed regularization strength instead of GCV's choice (to see the trade).
    #[arg(long)]
    pub lambda: Option<f64>,
    /// Leave out the rows with the sun and lamps as disks of their own (`probe+sun`,
    /// `shadows+sun`).
    #[arg(long)]
    pub no_sun: bool,
    /// Bake the bundle with this many bounces of interreflection (`[bake] bounces`; default: the
    /// pipeline's). The light from shadows solves with the same transport.
    #[arg(long)]
    pub bounces: Option<u32>,
    /// Bounces of the truth renderer (the camera frames and the reference): 0, direct light, as
    /// the default pipeline's bundle; 2 with `--bounces 2` for photo-like frames.
    #[arg(long, default_value_t = 0)]
    pub truth_bounces: u32,
    /// Paths per pixel of the truth renderer's interreflection.
    #[arg(long, default_value_t = 256)]
    pub truth_paths: u32,
}

/// Run the bench.
pub fn run(args: &ShadowsArgs) -> anyhow::Result<Vec<ShadowRow>> {
    super::check::outputs(args.json.as_deref(), None)?;
    let skies = super::trade::open_skies(&args.skies, args.env_dir.as_deref())?;
    for &n in &args.noise {
        if !(0.0..=0.5).contains(&n) {
            anyhow::bail!("--noise {n}: expected a fraction of full scale within 0..=0.5");
        }
    }
    for (flag, v, most) in [
        ("--bounces", args.bounces.unwrap_or(0), 4),
        ("--truth-bounces", args.truth_bounces, 4),
    ] {
        if v > most {
            anyhow::bail!("{flag} {v}: expected 0..={most} bounces (as `[bake] bounces`)");
        }
    }
    if args.truth_bounces > 0 && args.truth_paths == 0 {
        anyhow::bail!("--truth-paths 0: expected at least 1 path per pixel with --truth-bounces");
    }
    let mut p = match &args.pipeline {
        Some(path) => Pipeline::load(path)?,
        None if args.quick => {
            Pipeline::from_str(&small_shadows_text(), Path::new("pipelines/shadows.toml"))?
        }
        None => Pipeline::from_str(SHADOWS_PIPELINE, Path::new("pipelines/shadows.toml"))?,
    };
    relight::assemble::check_shadow_scene(&p)?;
    if let Some(b) = args.bounces {
        p.file.bake.bounces = b;
    }
    let bundle = cached_bundle(&p, &p.cache_path())?;
    eprintln!("observing the real scene's shadows ...");
    let t0 = Instant::now();
    let settings = ShadowSettings {
        max_pixels: args.pixels,
        lambda: args.lambda,
        ..Default::default()
    };
    let mut light = relight::assemble::shadow_light(&p, &bundle, settings)?;
    eprintln!(
        "{}, {:.1} s",
        relight::assemble::describe_shadow_light(&light),
        t0.elapsed().as_secs_f64()
    );
    let probe = parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml"))?;
    let sampler = ProbeSampler::new(&probe, bundle.dome());
    let detector = relight::sun::SunDetector::new(&probe, relight::sun::SunRule::default());
    let sun = (!args.no_sun).then(|| SunRows {
        camera: &p.camera,
        scene: &p.scene,
        detector: &detector,
        sampler: &sampler,
        settings: relight::sun::SunSettings::default(),
    });
    let mut all = Vec::new();
    for (k, (name, env)) in skies.iter().enumerate() {
        let bar = progress::rows(&format!("truth {name}"), u64::from(p.camera.size().1));
        let sky = ScoredSky::new(
            name,
            env.as_ref(),
            &p,
            &probe,
            &sampler,
            (
                args.truth_cells,
                TruthPaths {
                    bounces: args.truth_bounces,
                    paths: args.truth_paths,
                },
            ),
            k as u64,
            &|n| bar.set_position(n),
        )
        .map_err(|e| anyhow::anyhow!("sky {name}: {e}"))?;
        bar.finish_and_clear();
        let r = rows(&bundle, &sky, &mut light, &args.noise, sun.as_ref());
        print_rows(&r);
        all.extend(r);
    }
    if let Some(j) = &args.json {
        super::check::write_json(j, &all)?;
        eprintln!("wrote {}", j.display());
    }
    Ok(all)
}

fn print_rows(rows: &[ShadowRow]) {
    println!(
        "{:<14} {:<11} {:<12} {:>6} {:>9} {:>9} {:>6} {:>6} {:>9} {:>6} {:>9} {:>8} {:>7} {:>8} {:>4} {:>7}",
        "sky",
        "light",
        "case",
        "noise",
        "object",
        "shadow",
        "seen",
        "scale",
        "lambda",
        "dof",
        "condition",
        "residual",
        "solves",
        "ms",
        "suns",
        "sun err"
    );
    for r in rows {
        println!(
            "{:<14} {:<11} {:<12} {:>6.3} {:>8.2}% {:>8.2}% {:>6} {:>6.3} {:>9.2e} {:>6.1} {:>9.2e} {:>8.4} {:>6}{} {:>8.1} {:>4} {:>7}",
            r.sky,
            r.light,
            r.case,
            r.noise,
            100.0 * r.rel_rmse_object,
            100.0 * r.rel_rmse_shadow,
            if r.observable { "yes" } else { "NO" },
            r.light_scale,
            r.lambda,
            r.effective_parameters,
            r.condition,
            r.residual,
            r.solves,
            if r.converged { " " } else { "!" },
            r.ms,
            r.suns,
            r.sun_error_deg
                .map_or("-".to_string(), |e| format!("{e:.2}°"))
        );
    }
}
