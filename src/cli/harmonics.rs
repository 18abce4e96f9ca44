//! `relight bench harmonics`: the band-limited light model — harmonic images projected from the
//! bundle's cell frames — against the truth renderer, band by band.

use super::bake::cached_bundle;
use super::progress;
use super::trade::open_skies;
use anyhow::Context;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::config::{DEMO_PIPELINE, Pipeline, small_demo_text};
use relight::eval::accuracy::accuracy;
use relight::eval::bounces::cell_radiance;
use relight::eval::rig::{Rig, cap_eigenvalues, harmonic_images, relight};
use relight::eval::truth::{Quadrature, render_with};
use relight::harmonics::{CellHarmonics, SamplingPlan, band_limited_weights, harmonic_count};
use serde::Serialize;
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
    #[arg(long, value_delimiter = ',', default_value = "2,4,8")]
    pub rig_bands: Vec<u32>,
    /// Quadrature cells of the truth renderer's sky.
    #[arg(long, default_value_t = 16_384)]
    pub truth_cells: u32,
}

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct HarmonicsRow {
    /// The object's material: `diffuse` (the demo's).
    pub object: String,
    /// The sky.
    pub sky: String,
    /// How the harmonic images were made: `cells` (projected from the bundle's cell frames),
    /// `point` or `els` (from the simulated rig's images under point lights or extended sources).
    pub source: String,
    /// Band (0: the cells themselves, no band limit).
    pub band: u32,
    /// Input images: the bundle's cell frames, or the rig's captures (4B²).
    pub images: usize,
    /// Harmonic images an update relights (`B²`; the cells' count for band 0).
    pub harmonic_images: usize,
    /// Relative RMSE of object radiance against the truth.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the floor's shadow ratio against the truth (the cells' rows: the rig
    /// images the object only; its shadows come from the bundle).
    pub rel_rmse_shadow: Option<f64>,
}

/// Run the bench.
pub fn run(args: &HarmonicsArgs) -> anyhow::Result<Vec<HarmonicsRow>> {
    let skies = open_skies(&args.skies, None)?;
    if let Some(b) = args.bands.iter().find(|&&b| !(1..=32).contains(&b)) {
        anyhow::bail!("--bands: {b} is not a band in 1..=32");
    }
    if let Some(b) = args.rig_bands.iter().find(|&&b| !(1..=16).contains(&b)) {
        anyhow::bail!("--rig-bands: {b} is not a band in 1..=16 (4B² images each)");
    }
    let (text, origin) = if args.quick {
        (small_demo_text(), PathBuf::from("small-demo.toml"))
    } else {
        (DEMO_PIPELINE.to_string(), PathBuf::from("demo.toml"))
    };
    let p = Pipeline::from_str(&text, &origin)?;
    let bundle = cached_bundle(&p, &p.cache_path()).context("baking the demo")?;
    let top = args.bands.iter().copied().max().unwrap_or(1);
    // ȳ on an 8 × 8 grid per cell, once for the largest band (lower bands are its prefix).
    let all = CellHarmonics::new(&p.dome, top, 8);
    let kept: Vec<u32> = (0..bundle.sources() as u32).collect();
    // The simulated rig: the object's pixels under point lights and under extended sources (caps
    // as wide as the plan's elevation step, π/(2B)) at the plan's directions, once per band.
    let object_pixels = bundle.region().object.pixels.clone();
    let rig = Rig::new(&p.camera, &p.scene, &object_pixels);
    let rig_top = args.rig_bands.iter().copied().max().unwrap_or(1);
    let all_rig = CellHarmonics::new(&p.dome, rig_top.max(1), 8);
    let mut rig_harmonics = Vec::new();
    for &band in &args.rig_bands {
        let plan = SamplingPlan::driscoll_healy(band);
        let radius = std::f64::consts::PI / f64::from(2 * band);
        let bar = progress::count(
            &format!("rig, band {band}"),
            2 * plan.images() as u64,
            "images",
        );
        let point: Vec<_> = plan
            .samples
            .iter()
            .map(|s| {
                bar.inc(1);
                rig.point_image(glam::DVec3::from_array(s.direction))
            })
            .collect();
        let els: Vec<_> = plan
            .samples
            .iter()
            .map(|s| {
                bar.inc(1);
                rig.els_image(glam::DVec3::from_array(s.direction), radius, 4)
            })
            .collect();
        bar.finish_and_clear();
        let ones = vec![1.0; band as usize];
        rig_harmonics.push((band, "point", harmonic_images(&plan, &point, &ones)));
        rig_harmonics.push((
            band,
            "els",
            harmonic_images(&plan, &els, &cap_eigenvalues(radius, band)),
        ));
    }
    let mut rows = Vec::new();
    for (name, env) in &skies {
        let q = Quadrature::new(env.as_ref(), p.dome.spec().domain, args.truth_cells)?;
        let (_, h) = p.camera.size();
        let bar = progress::rows(&format!("truth {name}"), u64::from(h));
        let truth = render_with(&p.camera, &p.scene, &q, &|n| bar.set_position(n));
        bar.finish_and_clear();
        let r = cell_radiance(env.as_ref(), &p.dome);
        let mut sums = BlendSums::default();
        for &band in std::iter::once(&0).chain(&args.bands) {
            let w = if band == 0 {
                r.clone()
            } else {
                band_limited_weights(&prefix(&all, band), &r)
            };
            blend_into(&bundle, &w, &kept, &mut sums);
            let acc = accuracy(&bundle, &sums, &truth);
            rows.push(HarmonicsRow {
                object: "diffuse".into(),
                sky: name.clone(),
                source: "cells".into(),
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
        for (band, source, h) in &rig_harmonics {
            let l = prefix(&all_rig, *band).light_coefficients(&r);
            let got = relight(h, &l);
            let (mut num, mut den) = (0.0f64, 0.0f64);
            for (g, &px) in got.iter().zip(&object_pixels) {
                for (gc, tc) in g.iter().zip(&truth.with_object[px as usize]) {
                    let t = f64::from(*tc);
                    num += (f64::from(*gc) - t).powi(2);
                    den += t * t;
                }
            }
            rows.push(HarmonicsRow {
                object: "diffuse".into(),
                sky: name.clone(),
                source: (*source).into(),
                band: *band,
                images: 4 * (*band as usize).pow(2),
                harmonic_images: harmonic_count(*band),
                rel_rmse_object: if den > 0.0 { (num / den).sqrt() } else { 0.0 },
                rel_rmse_shadow: None,
            });
        }
    }
    println!(
        "{:<14} {:<8} {:<7} {:>5} {:>7} {:>9} {:>10} {:>10}",
        "sky", "object", "source", "band", "images", "harmonic", "object %", "shadow %"
    );
    for r in &rows {
        println!(
            "{:<14} {:<8} {:<7} {:>5} {:>7} {:>9} {:>10.2} {:>10}",
            r.sky,
            r.object,
            r.source,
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
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(rows)
}

/// The harmonics of band `band` out of those of a larger band (the first `band²` per cell).
fn prefix(all: &CellHarmonics, band: u32) -> CellHarmonics {
    let (h_all, h) = (harmonic_count(all.band), harmonic_count(band));
    CellHarmonics {
        band,
        means: all
            .means
            .chunks(h_all)
            .flat_map(|c| c[..h].iter().copied())
            .collect(),
        solid_angles: all.solid_angles.clone(),
    }
}
