//! `relight bench harmonics`: harmonic images — projected from the bundle's cell frames, or made
//! by the simulated rig from point lights or extended sources — against the truth renderer, band
//! by band, for the demo's diffuse object and for a glossy one.

use super::bake::cached_bundle;
use super::progress;
use super::trade::open_skies;
use anyhow::Context;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::config::Pipeline;
use relight::demo::{DEMO_PIPELINE, GLOSSY_PIPELINE, small_demo_text, small_glossy_text};
use relight::eval::accuracy::accuracy;
use relight::eval::bounces::cell_radiance;
use relight::eval::harmonics::{HarmonicsRow, object_error, prefix};
use relight::eval::rig::{Rig, cap_eigenvalues, harmonic_images, relight};
use relight::eval::truth::{Quadrature, render_with};
use relight::harmonics::{
    CellHarmonics, SamplingPlan, ShWindow, band_limited_weights, harmonic_count,
};
use std::path::PathBuf;

/// What `relight bench harmonics` was asked.
#[derive(Debug, clap::Args)]
pub struct HarmonicsArgs {
    /// Skies: procedural names or .exr files; repeat the flag for several.
    #[arg(long = "sky", default_values_t = ["sunny:40:60".to_string(), "overcast".to_string(), "room".to_string()])]
    pub skies: Vec<String>,
    /// Bands `B` (harmonics `l < B`, `B²` harmonic images), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,3,4,6,8,12,16")]
    pub bands: Vec<u32>,
    /// The 160x120 demo instead of the 640x480 one.
    #[arg(long)]
    pub quick: bool,
    /// Write the rows as a JSON list here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Bands of the simulated rig (point lights and extended sources at the plan's 4B²
    /// directions), comma-separated; empty for none.
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,12,16")]
    pub rig_bands: Vec<u32>,
    /// Quadrature cells of the truth renderer's sky.
    #[arg(long, default_value_t = 16_384, value_parser = super::check::at_least_one_u32)]
    pub truth_cells: u32,
    /// Objects to score, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [ObjectKind::Diffuse, ObjectKind::Glossy])]
    pub objects: Vec<ObjectKind>,
    /// Windows on the rig's harmonic images (`σ_l` on the light's coefficients against
    /// ringing), comma-separated: each rig row is scored with each.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [ShWindow::None])]
    pub windows: Vec<ShWindow>,
    /// Also every lat-long `.exr` map in this directory as a sky (named by its file stem):
    /// downloaded HDRIs, or `relight scene sky NAME -o DIR/NAME.exr`.
    #[arg(long, value_name = "DIR")]
    pub env: Option<PathBuf>,
}

/// Which object a row scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ObjectKind {
    /// The demo's Lambertian object.
    Diffuse,
    /// `pipelines/demo-glossy.toml`'s: a silver ball (GGX α = 0.1) and a copper ring (α = 0.3).
    Glossy,
}

impl ObjectKind {
    fn name(self) -> &'static str {
        match self {
            Self::Diffuse => "diffuse",
            Self::Glossy => "glossy",
        }
    }
}

/// Run the bench.
pub fn run(args: &HarmonicsArgs) -> anyhow::Result<Vec<HarmonicsRow>> {
    super::check::outputs(args.json.as_deref(), None)?;
    let skies = open_skies(&args.skies, args.env.as_deref())?;
    if let Some(b) = args.bands.iter().find(|&&b| !(1..=32).contains(&b)) {
        anyhow::bail!("--bands: {b} is not a band in 1..=32");
    }
    if let Some(b) = args.rig_bands.iter().find(|&&b| !(1..=16).contains(&b)) {
        anyhow::bail!("--rig-bands: {b} is not a band in 1..=16 (4B² images each)");
    }
    let (text, glossy_text, origin) = if args.quick {
        (
            small_demo_text(),
            small_glossy_text(),
            PathBuf::from("small-demo.toml"),
        )
    } else {
        (
            DEMO_PIPELINE.to_string(),
            GLOSSY_PIPELINE.to_string(),
            PathBuf::from("pipelines/demo.toml"),
        )
    };
    let p = Pipeline::from_str(&text, &origin)?;
    let glossy = Pipeline::from_str(&glossy_text, &origin.with_file_name("demo-glossy.toml"))?;
    let bundle = cached_bundle(&p, &p.cache_path()).context("baking the demo")?;
    let top = args.bands.iter().copied().max().unwrap_or(1);
    // ȳ on an 8 × 8 grid per cell, once for the largest band (lower bands are its prefix).
    let all = CellHarmonics::new(&p.dome, top, 8);
    let kept: Vec<u32> = (0..bundle.sources() as u32).collect();
    let object_pixels = bundle.region().object.pixels.clone();
    let rig_top = args.rig_bands.iter().copied().max().unwrap_or(1);
    let all_rig = CellHarmonics::new(&p.dome, rig_top.max(1), 8);
    let radiances: Vec<_> = skies
        .iter()
        .map(|(_, env)| cell_radiance(env.as_ref(), &p.dome))
        .collect();
    let mut rows = Vec::new();
    for &object in &args.objects {
        let po = match object {
            ObjectKind::Diffuse => &p,
            ObjectKind::Glossy => &glossy,
        };
        // The truth of this object under every sky.
        let mut truths = Vec::with_capacity(skies.len());
        for (name, env) in &skies {
            let q = Quadrature::new(env.as_ref(), p.dome.spec().domain, args.truth_cells)?;
            let (_, h) = po.camera.size();
            let bar = progress::rows(&format!("truth {} {name}", object.name()), u64::from(h));
            truths.push(render_with(&po.camera, &po.scene, &q, &|n| {
                bar.set_position(n)
            }));
            bar.finish_and_clear();
        }
        // The bundle's cell frames (a diffuse object's O_i), blended with each band's weights:
        // for the glossy object only the cells themselves, what a bundle alone would show.
        let bands: Vec<u32> = match object {
            ObjectKind::Diffuse => std::iter::once(0)
                .chain(args.bands.iter().copied())
                .collect(),
            ObjectKind::Glossy => vec![0],
        };
        let mut sums = BlendSums::default();
        for ((name, _), (truth, r)) in skies.iter().zip(truths.iter().zip(&radiances)) {
            for &band in &bands {
                let w = if band == 0 {
                    r.clone()
                } else {
                    band_limited_weights(&prefix(&all, band), r)
                };
                blend_into(&bundle, &w, &kept, &mut sums);
                let acc = accuracy(&bundle, &sums, truth);
                rows.push(HarmonicsRow {
                    object: object.name().into(),
                    sky: name.clone(),
                    source: "cells".into(),
                    window: "none".into(),
                    band,
                    images: bundle.sources(),
                    harmonic_images: if band == 0 {
                        bundle.sources()
                    } else {
                        harmonic_count(band)
                    },
                    rel_rmse_object: acc.rel_rmse_object,
                    rel_rmse_shadow: Some(acc.rel_rmse_shadow),
                });
            }
        }
        let rig = Rig::new(&po.camera, &po.scene, &object_pixels);
        let under = Under {
            skies: &skies,
            truths: &truths,
            radiances: &radiances,
        };
        rig_rows(
            args,
            object,
            &rig,
            &all_rig,
            &under,
            &object_pixels,
            &mut rows,
        );
    }
    rows.sort_by(|a, b| {
        (&a.object, &a.sky, &a.source, &a.window, a.band)
            .cmp(&(&b.object, &b.sky, &b.source, &b.window, b.band))
    });
    print_rows(&rows);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(rows)
}

/// The skies a bench row is measured under, with their truth and cell radiance.
struct Under<'a> {
    skies: &'a [(String, Box<dyn relight::env::Environment>)],
    truths: &'a [relight::eval::truth::TruthImages],
    radiances: &'a [Vec<glam::Vec3>],
}

/// The simulated rig's rows of `object`: its pixels under point lights and under extended
/// sources (caps as wide as the plan's elevation step, π/(2B)) at the plan's directions, relit
/// under every sky through every window.
fn rig_rows(
    args: &HarmonicsArgs,
    object: ObjectKind,
    rig: &Rig<'_>,
    all_rig: &CellHarmonics,
    under: &Under<'_>,
    object_pixels: &[u32],
    rows: &mut Vec<HarmonicsRow>,
) {
    for &band in &args.rig_bands {
        let plan = SamplingPlan::driscoll_healy(band);
        let radius = std::f64::consts::PI / f64::from(2 * band);
        for source in ["point", "els"] {
            let bar = progress::count(
                &format!("rig {} {source}, band {band}", object.name()),
                plan.images() as u64,
                "images",
            );
            let images: Vec<_> = plan
                .samples
                .iter()
                .map(|s| {
                    bar.inc(1);
                    let d = glam::DVec3::from_array(s.direction);
                    if source == "point" {
                        rig.point_image(d)
                    } else {
                        rig.els_image(d, radius, 4)
                    }
                })
                .collect();
            bar.finish_and_clear();
            let eigen = if source == "point" {
                vec![1.0; band as usize]
            } else {
                cap_eigenvalues(radius, band)
            };
            let h = harmonic_images(&plan, &images, &eigen);
            drop(images);
            for ((name, _), (truth, r)) in under
                .skies
                .iter()
                .zip(under.truths.iter().zip(under.radiances))
            {
                for &window in &args.windows {
                    let sigma = window.factors(band);
                    let l: Vec<_> = prefix(all_rig, band)
                        .light_coefficients(r)
                        .iter()
                        .zip(&sigma)
                        .map(|(l, s)| *l * *s)
                        .collect();
                    let got = relight(&h, &l);
                    rows.push(HarmonicsRow {
                        object: object.name().into(),
                        sky: name.clone(),
                        source: source.into(),
                        window: window.name().into(),
                        band,
                        images: plan.images(),
                        harmonic_images: harmonic_count(band),
                        rel_rmse_object: object_error(&got, &truth.with_object, object_pixels),
                        rel_rmse_shadow: None,
                    });
                }
            }
        }
    }
}

/// The rows as a table on standard output.
fn print_rows(rows: &[HarmonicsRow]) {
    println!(
        "{:<8} {:<16} {:<7} {:<8} {:>5} {:>7} {:>9} {:>10} {:>10}",
        "object", "sky", "source", "window", "band", "images", "harmonic", "object %", "shadow %"
    );
    for r in rows {
        println!(
            "{:<8} {:<16} {:<7} {:<8} {:>5} {:>7} {:>9} {:>10.2} {:>10}",
            r.object,
            r.sky,
            r.source,
            r.window,
            if r.band == 0 {
                "cells".to_string()
            } else {
                r.band.to_string()
            },
            r.images,
            r.harmonic_images,
            100.0 * r.rel_rmse_object,
            r.rel_rmse_shadow
                .map_or("-".to_string(), |s| format!("{:.2}", 100.0 * s))
        );
    }
}
