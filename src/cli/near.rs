//! `relight bench near`: the radiance map of a room's near sources against the distant model, on
//! the synthetic room around the shadows scene.

use super::bake::cached_bundle;
use super::progress;
use relight::config::Pipeline;
use relight::demo::{SHADOWS_PIPELINE, small_shadows_text};
use relight::eval::near::{
    NearRow, NearSampling, PROBE_POSITION, SYNTHETIC_LAMP_PATCHES, TwoViews, measure,
    synthetic_room, textured_room,
};
use std::path::{Path, PathBuf};

/// What `relight bench near` was asked.
#[derive(Debug, clap::Args)]
pub struct NearArgs {
    /// The 160x120 scene (seconds) instead of 640x480 (a few minutes).
    #[arg(long)]
    pub quick: bool,
    /// How far to move the object across the room (metres, along +x; the probe stays where it
    /// is), comma-separated: one pair of rows each.
    #[arg(long, value_delimiter = ',', default_value = "0,0.5,1")]
    pub offsets: Vec<f64>,
    /// Samples per side of each patch per pixel in the patches' frames (the bake's estimate).
    #[arg(long, default_value_t = 8, value_parser = super::check::at_least_one_u32)]
    pub samples: u32,
    /// Midpoint subdivisions of each patch in the truth renderer (4^N exact sub-triangles).
    #[arg(long, default_value_t = 3)]
    pub truth_levels: u32,
    /// The second probe view's offset along +x (m) from which the `map-located` row finds the
    /// lamps in space (with the first view); 0: no such row.
    #[arg(long, default_value_t = 0.5)]
    pub second_view: f64,
    /// The room: `plain` (uniform walls) or `textured` (walls and ceiling in 0.8 m cells of
    /// varied brightness: corners for `--reconstruct`).
    #[arg(long, default_value = "plain", value_parser = ["plain", "textured"])]
    pub room: String,
    /// The `map-reconstructed` row: the whole room's geometry from the probe frame and a second
    /// one this far along +x (m), nothing given (`relight calib room`'s reconstruction; wants
    /// `--room textured`); 0: no such row.
    #[arg(long, default_value_t = 0.0)]
    pub reconstruct: f64,
    /// Write the rows as a JSON list of objects.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Run the bench.
pub fn run(args: &NearArgs) -> anyhow::Result<Vec<NearRow>> {
    super::check::outputs(args.json.as_deref(), None)?;
    for &o in &args.offsets {
        if !(0.0..=1.5).contains(&o) {
            anyhow::bail!(
                "--offsets {o}: expected 0..=1.5 m (the object and its camera stay inside the room)"
            );
        }
    }
    if !(-1.5..=1.5).contains(&args.second_view) {
        anyhow::bail!(
            "--second-view {}: expected -1.5..=1.5 m (the probe stays inside the room)",
            args.second_view
        );
    }
    if args.truth_levels > 6 {
        anyhow::bail!("--truth-levels {}: expected 0..=6", args.truth_levels);
    }
    let text = if args.quick {
        small_shadows_text()
    } else {
        SHADOWS_PIPELINE.to_string()
    };
    let p = Pipeline::from_str(&text, Path::new("pipelines/shadows.toml"))?;
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let calib = relight::assemble::probe_calib(&p)?;
    if !(-1.5..=1.5).contains(&args.reconstruct) {
        anyhow::bail!(
            "--reconstruct {}: expected -1.5..=1.5 m (the probe stays inside the room)",
            args.reconstruct
        );
    }
    let room = if args.room == "textured" {
        textured_room(0.8)
    } else {
        synthetic_room()
    };
    let sampling = NearSampling {
        side: args.samples,
        truth_levels: args.truth_levels,
        two_views: (args.second_view != 0.0).then_some(TwoViews {
            step: glam::DVec3::new(args.second_view, 0.0, 0.0),
            lamp_patches: SYNTHETIC_LAMP_PATCHES,
        }),
        reconstruct: (args.reconstruct != 0.0).then_some(glam::DVec3::new(
            args.reconstruct,
            0.0,
            0.0,
        )),
    };
    let (_, h) = p.camera.size();
    let mut rows = Vec::new();
    for &o in &args.offsets {
        let bar = progress::rows(&format!("truth, object moved {o} m"), u64::from(h));
        let pair = measure(
            &p,
            &bundle,
            &calib,
            (&room, PROBE_POSITION),
            glam::DVec3::new(o, 0.0, 0.0),
            sampling,
            &|r| bar.set_position(r),
        );
        bar.finish_and_clear();
        rows.extend(pair);
    }
    println!(
        "{:<12} {:>7} {:>8} {:>8} {:>8} {:>10} {:>8} {:>10} {:>10} {:>7} {:>9}",
        "model",
        "moved",
        "object",
        "shadow",
        "sources",
        "update ms",
        "trace s",
        "near MB",
        "bundle MB",
        "unseen",
        "lamp err"
    );
    for r in &rows {
        println!(
            "{:<12} {:>6.2}m {:>7.2}% {:>7.2}% {:>8} {:>10.2} {:>8.2} {:>10.1} {:>10.1} {:>7} {:>8.3}m",
            r.model,
            r.offset_m,
            100.0 * r.rel_rmse_object,
            100.0 * r.rel_rmse_shadow,
            r.sources,
            r.update_ms,
            r.trace_s,
            r.near_bytes as f64 / 1e6,
            r.bundle_bytes as f64 / 1e6,
            r.unseen,
            r.lamp_error_m
        );
    }
    if let Some(j) = &args.json {
        super::check::write_json(j, &rows)?;
        eprintln!("wrote {}", j.display());
    }
    Ok(rows)
}
