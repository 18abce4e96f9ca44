//! `relight calib check`: the scene model's predictions drawn on a camera frame (see
//! `relight::composite::overlay`).

use super::bake::cached_bundle;
use super::still::read_photo;
use anyhow::Context;
use glam::DVec3;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::composite::overlay::{SHADOW_OUTLINE, SILHOUETTE, draw};
use relight::config::Pipeline;
use std::path::PathBuf;

/// What `relight calib check` was asked.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The pipeline file (its camera pose and lens, scene and dome).
    pub pipeline: PathBuf,
    /// A frame of that camera (PNG or JPEG, sRGB, uncropped).
    pub frame: PathBuf,
    /// Output PNG: the frame with the object's silhouette (cyan), its predicted shadow's outline
    /// (magenta) and the ground frame's axes (x red, y green, z blue) drawn on it.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The light the shadow is predicted under: a procedural sky (sunny[:ELEV[:AZ]],
    /// sunset[:AZ], overcast, room[:AZ]) or a lat-long .exr file (its `chromaticities` honoured);
    /// its sun and lamps traced as disks of their own, the rest through the dome.
    #[arg(long, default_value = "sunny:40:60")]
    pub sky: String,
    /// Length of the drawn axes, metres (0: none).
    #[arg(long, default_value_t = 0.25)]
    pub axes: f64,
}

/// Run it: print what was drawn.
pub fn check(args: &CheckArgs) -> anyhow::Result<()> {
    if !(args.axes.is_finite() && args.axes >= 0.0) {
        anyhow::bail!(
            "--axes {}: expected a length in metres, 0 or more",
            args.axes
        );
    }
    let p = Pipeline::load(&args.pipeline)?;
    let mut frame = read_photo(&p, &args.frame, &args.pipeline)?;
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let env =
        relight::env::open_environment(&args.sky).with_context(|| format!("--sky {}", args.sky))?;
    // The sky's disks (a sun, lamps) as sources of their own, traced for their direction and
    // size as `[run] sun` does, so that their shadows' edges are not a cell's blur; the rest of
    // the sky through the dome.
    let dome = relight::light::sampling_dome(&bundle);
    let rest = relight::env::WithoutDisks(env.as_ref());
    let r = relight::eval::bounces::cell_radiance(&rest, dome);
    let (w, kept) = relight::light::every_source(&bundle, &r);
    let mut sums = BlendSums::default();
    blend_into(&bundle, &w, &kept, &mut sums);
    let disks = env.disks();
    if !disks.is_empty() {
        let frames = relight::sun::SunTracer {
            camera: &p.camera,
            scene: &p.scene,
            bundle: &bundle,
            side: relight::sun::SunSettings::default().side,
        }
        .trace(&disks);
        let add: Vec<_> = frames
            .iter()
            .zip(&disks)
            .map(|(f, d)| (f, d.radiance.as_vec3()))
            .collect();
        relight::sun::SunFrames::add_all(&add, &mut sums);
    }
    let axes = if args.axes > 0.0 {
        axis_segments(&p, args.axes)
    } else {
        Vec::new()
    };
    let drawn = draw(&bundle, &sums, &axes, &mut frame);
    let (fw, fh) = p.camera.size();
    relight::image_io::write_png_bytes(&args.output, fw, fh, &frame)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: silhouette {} px ({:?}), shadow outline under {} {} px ({:?}), axes {} px ({} of 3 \
         in view) -> {}",
        args.frame.display(),
        drawn.silhouette,
        SILHOUETTE,
        args.sky,
        drawn.shadow,
        SHADOW_OUTLINE,
        drawn.segments,
        axes.len(),
        args.output.display()
    );
    Ok(())
}

/// The ground frame's axes from the origin, `len` metres each, as pixel segments (those whose
/// both ends the camera sees).
fn axis_segments(p: &Pipeline, len: f64) -> Vec<(glam::DVec2, glam::DVec2, [u8; 3])> {
    let origin = DVec3::ZERO;
    [
        (DVec3::X, [255, 0, 0]),
        (DVec3::Y, [0, 255, 0]),
        (DVec3::Z, [0, 0, 255]),
    ]
    .into_iter()
    .filter_map(|(d, c)| {
        let a = p.camera.project(origin)?;
        let b = p.camera.project(origin + len * d)?;
        Some((a, b, c))
    })
    .collect()
}

/// `relight calib`'s subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum CalibCommand {
    /// Draw the scene model's predictions on a camera frame — the object's silhouette, its
    /// shadow's outline under a light, the ground frame's axes — so that a wrong camera pose (or
    /// lens, or scene) shows at once as outlines that miss the frame's own edges.
    Check(CheckArgs),
}

/// Run a `relight calib` subcommand.
pub fn run(c: &CalibCommand) -> anyhow::Result<()> {
    match c {
        CalibCommand::Check(a) => check(a),
    }
}
