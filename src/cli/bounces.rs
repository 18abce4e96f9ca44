//! `relight bench bounces`: what diffuse interreflection in the bake buys, against a truth
//! renderer with more bounces; bake time and bytes per bounce count; a crop of the red ring's
//! colour bleeding on the floor.

use super::bake::cached_bundle;
use super::progress;
use super::trade::open_skies;
use anyhow::Context;
use relight::color::linear_to_srgb;
use relight::composite::Compositor;
use relight::config::{Pipeline, TomlEdit};
use relight::demo::{DEMO_PIPELINE, small_demo_text};
use relight::env::Environment;
use relight::eval::bounces::{
    Baked, Blend, BounceRow, cell_radiance, score, sun_blends, truth_ratio,
};
use relight::eval::truth::{Quadrature, TruthBounces, render_with_bounces};
use std::path::{Path, PathBuf};

/// What `relight bench bounces` was asked.
#[derive(Debug, clap::Args)]
pub struct BouncesArgs {
    /// Pipeline file to measure. Default: the embedded demo at 320x240 (its lens scaled by 1/2;
    /// 160x120 with --quick).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Skies: procedural names (sunny[:ELEV[:AZ]], sunset[:AZ], overcast, room[:AZ]) or .exr
    /// files; repeat the flag for several.
    #[arg(long = "sky", default_values_t = ["sunny:40:60".to_string(), "overcast".to_string()])]
    pub skies: Vec<String>,
    /// Bounce counts to bake, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    pub bounces: Vec<u32>,
    /// Bounces of the truth renderer the bundles are scored against.
    #[arg(long, default_value_t = 2)]
    pub truth_bounces: u32,
    /// Paths per pixel of the truth renderer's interreflection.
    #[arg(long, default_value_t = 256)]
    pub truth_paths: u32,
    /// Quadrature cells of the truth renderer's sky at the pixels (path vertices use 1024).
    #[arg(long, default_value_t = 16_384, value_parser = super::check::at_least_one_u32)]
    pub truth_cells: u32,
    /// The 160x120 demo (a few minutes) instead of the 320x240 one.
    #[arg(long)]
    pub quick: bool,
    /// Output directory for ring.png (the colour-bleeding crop) and rows.json.
    #[arg(long, default_value = "out/bounces")]
    pub out: PathBuf,
    /// Also write the rows as a JSON list here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Paths per pixel of the bakes' bounces (`[bake] bounce_samples`), comma-separated: one
    /// bundle per bounce count above 0 and value.
    #[arg(long, value_delimiter = ',', default_value = "256")]
    pub bounce_samples: Vec<u32>,
    /// `[bake] penumbra_strata` for every bundle (finer strata where a shadow edge crosses a
    /// cell: less of the direct light's own noise in the ratio).
    #[arg(long)]
    pub penumbra_strata: Option<u32>,
    /// Timing repeats of each blend (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// The adaptive demo's dome instead of 400 flat cells: 100 coarse cells split 8 x 8 (6400
    /// fine), 2 x 2 strata per fine cell, as pipelines/demo-adaptive.toml; with bounces the
    /// bounced light is baked on the coarse cells (`bounce sources`). Every fine cell is blended
    /// at its own weight.
    #[arg(long)]
    pub adaptive: bool,
    /// With --adaptive: also bake each bounce bundle with its bounce sources replaced by their
    /// low-rank basis (`[bake] bounce_basis`, the relative residual), comma-separated, e.g.
    /// 0.01,0.03: one more row per value, scored on the same truth.
    #[arg(long, value_delimiter = ',')]
    pub bounce_basis: Vec<f32>,
}

/// Run the bench.
pub fn run(args: &BouncesArgs) -> anyhow::Result<Vec<BounceRow>> {
    super::check::outputs(args.json.as_deref(), Some(&args.out))?;
    let skies = open_skies(&args.skies, None)?;
    let (text, origin) = match &args.pipeline {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.clone(),
        ),
        None if args.quick => (small_demo_text(), PathBuf::from("small-demo.toml")),
        None => (half_demo_text()?, PathBuf::from("half-demo.toml")),
    };
    let text = if args.adaptive {
        TomlEdit::parse(&text)?
            .set("dome.cells", 100)?
            .set("bake.strata", 2)?
            .add("bake.fine_split", 8)?
            .text()
    } else {
        text
    };
    check_args(args)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let (bundles, twins) = bake_all(args, &text, &origin)?;
    let p = &bundles[0].3.0;
    let domain = p.dome.spec().domain;
    let (_, h) = p.camera.size();
    let mut rows = Vec::new();
    // The dome the light is sampled on: the fine level of a nested bundle.
    let dome = relight::light::sampling_dome(&bundles[0].3.1);
    for (si, (name, sky)) in skies.iter().enumerate() {
        let r = cell_radiance(sky.as_ref(), dome);
        let cells = relight::env::CellsEnv::new(dome.clone(), r.clone());
        for (light, env) in [("sky", sky.as_ref()), ("cells", &cells as &dyn Environment)] {
            let q = Quadrature::new(env, domain, args.truth_cells)?;
            let vertex = Quadrature::new(env, domain, 1024)?;
            let bar = progress::rows(&format!("truth {name} ({light})"), u64::from(h));
            let truth = render_with_bounces(
                &p.camera,
                &p.scene,
                &q,
                &TruthBounces {
                    bounces: args.truth_bounces,
                    paths: args.truth_paths,
                    seed: 11,
                    vertex: &vertex,
                },
                &|n| bar.set_position(n),
            );
            bar.finish_and_clear();
            // The light's blends of every bundle: its cells; under a sky with disks also the
            // disks as sources of their own (`sun`), scored against the same truth.
            let mut blends = vec![(
                light,
                bundles
                    .iter()
                    .map(|(_, _, _, (_, bundle))| score(bundle, &r, &truth, args.repeats))
                    .collect::<Vec<_>>(),
            )];
            if light == "sky" && !sky.disks().is_empty() {
                blends.push((
                    "sun",
                    sun_blends(sky.as_ref(), p, &bundles, &truth, args.repeats),
                ));
            }
            let t_ratio = truth_ratio(&truth, &bundles[0].3.1);
            for (light, scored) in &blends {
                let blend = Blend {
                    sky: name,
                    light,
                    scored,
                    radiance: &r,
                    t_ratio: &t_ratio,
                    truth_bounces: args.truth_bounces,
                };
                let composites = blend.rows(&bundles, &twins, &mut rows);
                if si == 0 && *light == "sky" {
                    write_ring_crop(&args.out.join("ring.png"), p, &truth, &composites)?;
                }
            }
        }
    }
    print_table(&rows);
    let json = serde_json::to_string_pretty(&rows)?;
    std::fs::write(args.out.join("rows.json"), &json)
        .with_context(|| format!("writing {}", args.out.join("rows.json").display()))?;
    if let Some(path) = &args.json {
        std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(rows)
}

/// The counts and residuals the flags give, before anything is baked.
fn check_args(args: &BouncesArgs) -> anyhow::Result<()> {
    if args.bounces.is_empty() {
        anyhow::bail!("--bounces: give at least one count, e.g. 0,1,2");
    }
    if !args.bounce_basis.is_empty() && !args.adaptive {
        anyhow::bail!(
            "--bounce-basis compresses the bounce sources of a nested dome: add --adaptive"
        );
    }
    if let Some(e) = args.bounce_basis.iter().find(|e| !(**e > 0.0 && **e < 1.0)) {
        anyhow::bail!("--bounce-basis {e}: expected residual fractions in (0, 1), e.g. 0.03");
    }
    if args.bounce_samples.is_empty() || args.bounce_samples.contains(&0) {
        anyhow::bail!("--bounce-samples: give path counts of at least 1, e.g. 64,256");
    }
    Ok(())
}

/// Every bundle the flags name, from the cache or baked; and the bake's noise from a second bake
/// with another seed, of the direct-only bundle and of the first bounce count above 0, per sample
/// count (bounces, samples, bundle).
#[allow(clippy::type_complexity)]
fn bake_all(
    args: &BouncesArgs,
    text: &str,
    origin: &Path,
) -> anyhow::Result<(Vec<Baked>, Vec<(u32, u32, relight::bundle::Bundle)>)> {
    let bake = |b: u32,
                samples: u32,
                basis: f32,
                seed_offset: u64|
     -> anyhow::Result<(Pipeline, relight::bundle::Bundle)> {
        let mut p = Pipeline::from_str(text, origin)?;
        p.file.bake.bounces = b;
        p.file.bake.bounce_samples = samples;
        p.file.bake.bounce_basis = basis;
        p.file.bake.seed += seed_offset;
        if args.penumbra_strata.is_some() {
            p.file.bake.penumbra_strata = args.penumbra_strata;
        }
        eprintln!(
            "bundle with {b} bounces, {samples} paths a pixel{} (seed {})",
            if basis > 0.0 {
                format!(", bounce basis {basis}")
            } else {
                String::new()
            },
            p.file.bake.seed
        );
        let bundle = cached_bundle(&p, &p.cache_path())
            .with_context(|| format!("baking {} with bounces = {b}", origin.display()))?;
        Ok((p, bundle))
    };
    let mut bundles = Vec::new();
    let mut twins = Vec::new();
    let first_bounce = args.bounces.iter().copied().find(|&b| b > 0);
    for &b in &args.bounces {
        if b == 0 {
            bundles.push((b, 0, 0.0, bake(b, 256, 0.0, 0)?));
            twins.push((b, 0, bake(b, 256, 0.0, 1)?.1));
            continue;
        }
        for &s in &args.bounce_samples {
            bundles.push((b, s, 0.0, bake(b, s, 0.0, 0)?));
            if Some(b) == first_bounce {
                twins.push((b, s, bake(b, s, 0.0, 1)?.1));
            }
            for &e in &args.bounce_basis {
                bundles.push((b, s, e, bake(b, s, e, 0)?));
            }
        }
    }
    Ok((bundles, twins))
}

/// The embedded demo at 320x240: its lens scaled by 1/2.
fn half_demo_text() -> anyhow::Result<String> {
    Ok(TomlEdit::parse(DEMO_PIPELINE)?
        .set("camera.lens.width", 320)?
        .set("camera.lens.height", 240)?
        .set("camera.lens.fx", 270.0)?
        .set("camera.lens.fy", 270.0)?
        .set("camera.lens.cx", 160.75)?
        .set("camera.lens.cy", 119.5)?
        .text())
}

fn print_table(rows: &[BounceRow]) {
    println!(
        "{:<14} {:<6} {:<7} {:>7} {:>6} {:>12} {:>6} {:>10} {:>10} {:>9} {:>7} {:>9} {:>10} {:>9} {:>8}",
        "sky",
        "light",
        "dome",
        "bounces",
        "paths",
        "bounce frames",
        "truth",
        "object %",
        "shadow %",
        "max err",
        "ratio",
        "bake s",
        "bytes MB",
        "blend ms",
        "noise %"
    );
    for r in rows {
        println!(
            "{:<14} {:<6} {:<7} {:>7} {:>6} {:>12} {:>6} {:>10.2} {:>10.2} {:>9.3} {:>7.3} {:>9.1} {:>10.1} {:>9.2} {:>8}",
            r.sky,
            r.light,
            r.dome,
            r.bounces,
            r.bounce_samples,
            if r.bounce_basis > 0.0 {
                format!("{} ({})", r.bounce_frames, r.bounce_basis)
            } else {
                r.bounce_frames.to_string()
            },
            r.truth_bounces,
            100.0 * r.rel_rmse_object,
            100.0 * r.rel_rmse_shadow,
            r.max_shadow_error,
            r.max_ratio,
            r.bake_seconds,
            r.bundle_bytes as f64 / 1e6,
            r.blend_ms,
            match (r.bake_noise_object, r.bake_noise_shadow) {
                (Some(o), Some(s)) => format!("{:.1}/{:.1}", 100.0 * o, 100.0 * s),
                _ => "-".into(),
            }
        );
    }
}

/// Side by side around the red ring, 3× enlarged: the composite of each bundle over the truth
/// renderer's image without the object (standing in for the camera), the truth with it, and what
/// the most bounces add to the composite (8× about mid-grey).
fn write_ring_crop(
    path: &Path,
    p: &Pipeline,
    truth: &relight::eval::truth::TruthImages,
    composites: &[(u32, &relight::bundle::Bundle, relight::blend::BlendSums)],
) -> anyhow::Result<()> {
    let (w, h) = p.camera.size();
    // Exposure: the lit floor's 99th luminance percentile at 0.8.
    let mut lum: Vec<f32> = truth
        .without_object
        .iter()
        .map(|c| relight::color::luminance(glam::Vec3::from(*c)))
        .collect();
    lum.sort_by(f32::total_cmp);
    let exposure = 0.8 / lum[lum.len() * 99 / 100].max(1e-12);
    let encode = |img: &[[f32; 3]]| -> Vec<u8> {
        img.iter()
            .flat_map(|c| c.map(|v| (linear_to_srgb(v * exposure) * 255.0 + 0.5) as u8))
            .collect()
    };
    let camera = encode(&truth.without_object);
    let mut panels: Vec<Vec<u8>> = Vec::new();
    for (_, bundle, sums) in composites {
        let mut scaled = sums.clone();
        for v in &mut scaled.object {
            *v = v.map(|x| x * exposure);
        }
        let mut out = Vec::new();
        Compositor::default().composite(bundle, &scaled, &camera, w, h, &mut out)?;
        panels.push(out);
    }
    panels.push(encode(&truth.with_object));
    // What the bounces add, 8× amplified about mid-grey: the last composite less the first.
    if panels.len() >= 3 {
        let (first, last) = (&panels[0], &panels[panels.len() - 2]);
        let diff = first
            .iter()
            .zip(last)
            .map(|(a, b)| (128.0 + 8.0 * (f32::from(*b) - f32::from(*a))).clamp(0.0, 255.0) as u8)
            .collect();
        panels.push(diff);
    }
    // The ring's centre, from the demo scene; a box a fifth of the frame wide around it.
    let centre = p
        .camera
        .project(glam::DVec3::new(0.52, -0.28, 0.045))
        .unwrap_or(glam::DVec2::new(f64::from(w) / 2.0, f64::from(h) / 2.0));
    let (cw, ch) = ((w / 5).max(8), (h / 5).max(6));
    let x0 = (centre.x as i64 - i64::from(cw) / 2).clamp(0, i64::from(w - cw)) as u32;
    let y0 = (centre.y as i64 - i64::from(ch) / 2 - i64::from(ch) / 6).clamp(0, i64::from(h - ch))
        as u32;
    let k = 3u32;
    let (pw, ph) = (cw * k, ch * k);
    let total_w = pw * panels.len() as u32 + 4 * (panels.len() as u32 - 1);
    let mut img = vec![255u8; 3 * (total_w * ph) as usize];
    for (i, panel) in panels.iter().enumerate() {
        let ox = i as u32 * (pw + 4);
        for y in 0..ph {
            for x in 0..pw {
                let (sx, sy) = (x0 + x / k, y0 + y / k);
                let s = 3 * (sy * w + sx) as usize;
                let d = 3 * (y * total_w + ox + x) as usize;
                img[d..d + 3].copy_from_slice(&panel[s..s + 3]);
            }
        }
    }
    relight::image_io::write_png_bytes(path, total_w, ph, &img)?;
    eprintln!(
        "wrote {} (composites with {} bounces, the truth, then the last less the first, 8x about grey)",
        path.display(),
        composites
            .iter()
            .map(|c| c.0.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
