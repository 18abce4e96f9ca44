//! `relight calib check`: the scene model's predictions drawn on a camera frame (see
//! `relight::composite::overlay`).

use super::bake::cached_bundle;
use super::still::read_photo;
use anyhow::Context;
use glam::DVec3;
use relight::blend::{BlendSums, tiled::blend_into};
use relight::composite::overlay::{MISFIT, SHADOW_OUTLINE, SILHOUETTE, draw};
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
    /// (magenta) and the ground frame's axes (x red, y green, z blue) drawn on it; in a scene with
    /// real occluders, the observed pixels that the light solved from the frame's own shadows
    /// misses (amber: where the model does not fit the frame).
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
    super::check::output_file("-o", &args.output)?;
    let mut frame = read_photo(&p, &args.frame, &args.pipeline)?;
    let env =
        relight::env::open_environment(&args.sky).with_context(|| format!("--sky {}", args.sky))?;
    let bundle = cached_bundle(&p, &p.cache_path())?;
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
    if !p.file.scene.proxy.is_empty() {
        frame_fit(&p, &bundle, &args.frame, &mut frame)?;
    }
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

/// A scene with real occluders: the light solved from `frame`'s own shadows, and the observed
/// pixels it misses by more than the broad level painted amber on `frame` (before the outlines are
/// drawn over them), with the scene fit said: where the model does not fit the frame.
fn frame_fit(
    p: &Pipeline,
    bundle: &relight::bundle::Bundle,
    path: &std::path::Path,
    frame: &mut [u8],
) -> anyhow::Result<()> {
    let mut light = relight::assemble::shadow_light(p, bundle, Default::default())?;
    let linear = relight::color::decode_srgb8(frame);
    let est = light.estimate(&linear);
    let fit = relight::inverse::fit::scene_fit(&light, &est, &linear);
    for &j in &fit.misfit_pixels {
        let j = 3 * j as usize;
        frame[j..j + 3].copy_from_slice(&MISFIT);
    }
    if fit.fits() {
        eprintln!(
            "{}: the light solved from its shadows fits the scene model: {} of {} observed pixels \
             ({:?}) off by more than {:.0} % of the scene's level, residual {:.1} %",
            path.display(),
            fit.misfit_pixels.len(),
            fit.pixels,
            MISFIT,
            100.0 * relight::inverse::fit::BROAD_LEVEL,
            100.0 * fit.residual
        );
    } else {
        eprintln!(
            "{}: does not fit the scene model ({:?}: the pixels off): {}",
            path.display(),
            MISFIT,
            fit.explain()
        );
    }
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

/// What `relight calib radiometry` was asked.
#[derive(Debug, clap::Args)]
pub struct RadiometryArgs {
    /// The pipeline file (its camera, scene, dome and [run] probe_calib).
    pub pipeline: PathBuf,
    /// A directory of frame pairs taken together: `camera*.png` (or .jpg) from the pipeline's
    /// camera and `probe*.exr` (or .png) from its probe, paired in name order.
    pub dir: PathBuf,
    /// Also write the fit as JSON here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// The files in `dir` whose name starts with `prefix` and ends with one of `exts`, sorted.
fn files(dir: &std::path::Path, prefix: &str, exts: &[&str]) -> anyhow::Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.starts_with(prefix)
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| exts.iter().any(|x| e.eq_ignore_ascii_case(x)))
        })
        .collect();
    v.sort();
    Ok(v)
}

/// `relight calib radiometry`: the probe-to-camera scale per channel from frame pairs
/// ([`relight::probe::radiometry`]).
pub fn radiometry(
    args: &RadiometryArgs,
) -> anyhow::Result<relight::probe::radiometry::RadiometryFit> {
    use relight::probe::ProbeSampler;
    let p = Pipeline::load(&args.pipeline)?;
    let cameras = files(&args.dir, "camera", &["png", "jpg", "jpeg"])?;
    let probes = files(&args.dir, "probe", &["exr", "png", "jpg", "jpeg"])?;
    if cameras.is_empty() || cameras.len() != probes.len() {
        anyhow::bail!(
            "{}: expected pairs of camera*.png and probe*.exr (or .png) frames taken together,              found {} camera and {} probe frames",
            args.dir.display(),
            cameras.len(),
            probes.len()
        );
    }
    let bundle = cached_bundle(&p, &p.cache_path())?;
    let calib = relight::assemble::probe_calib(&p)?;
    let sampler = ProbeSampler::new(&calib, relight::light::sampling_dome(&bundle));
    let decode = relight::color::srgb8_to_linear_table();
    let region = bundle.region();
    let mut fitter = relight::probe::radiometry::RadiometryFitter::default();
    let mut sums = BlendSums::default();
    for (camera, probe) in cameras.iter().zip(&probes) {
        let frame = read_photo(&p, camera, &args.pipeline)?;
        let image = super::still::read_probe_image(probe)?;
        let view = image.view();
        let r = sampler
            .sample(&view)
            .with_context(|| format!("sampling the probe image {}", probe.display()))?
            .radiance;
        let (w, kept) = relight::light::every_source(&bundle, &r);
        blend_into(&bundle, &w, &kept, &mut sums);
        // The real surfaces the bundle stores (the camera sees them without the object): their
        // predicted radiance, albedo ⊙ Σ r_i Tˢ_i.
        for (k, &px) in region.influence.pixels.iter().enumerate() {
            let albedo = bundle.albedo(true, k);
            for c in 0..3 {
                let code = frame[3 * px as usize + c];
                fitter.add(
                    c,
                    code,
                    decode[usize::from(code)],
                    albedo[c] * sums.unshadowed[k][c],
                );
            }
        }
    }
    let fit = fitter.fit().ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no usable ground pixel (camera codes {}..={} on the bundle's real surfaces) in              any frame",
            args.dir.display(),
            relight::probe::radiometry::MIN_CODE,
            relight::probe::radiometry::MAX_CODE
        )
    })?;
    let old = calib.radiometry.scale;
    let new: Vec<String> = (0..3)
        .map(|c| format!("{:.4}", f64::from(old[c]) * fit.factor[c]))
        .collect();
    println!(
        "{} frame pairs, {} samples a channel: the camera is {:.4} / {:.4} / {:.4} (R/G/B) times          the light the probe predicts, relative residual {:.2} / {:.2} / {:.2} %",
        cameras.len(),
        fit.samples[1],
        fit.factor[0],
        fit.factor[1],
        fit.factor[2],
        100.0 * fit.residual[0],
        100.0 * fit.residual[1],
        100.0 * fit.residual[2]
    );
    println!(
        "put this in the probe calibration's [radiometry] (now scale = [{}, {}, {}]):\nscale = [{}]",
        old[0],
        old[1],
        old[2],
        new.join(", ")
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&fit)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(fit)
}

/// What `relight calib response` was asked.
#[derive(Debug, clap::Args)]
pub struct ResponseArgs {
    /// A directory of exposures of one still scene from the probe camera (PNG or JPEG, at least
    /// two; a scene of widely varied radiance, a lamp, shadows and a window, not the sky alone),
    /// with their times in `exposures.txt` (`NAME SECONDS` a line) unless --times gives them.
    pub dir: PathBuf,
    /// The exposure times in seconds, in the frames' order (names in natural order), e.g.
    /// `--times 1/30,1/100,1/300,1/1000`.
    #[arg(long, value_delimiter = ',')]
    pub times: Option<Vec<String>>,
    /// Write the curve here (CSV, `code,r,g,b`); default: `response.csv` in DIR.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// A probe calibration (TOML) to point at the curve: its `[response] file` is set.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Smoothness, relative to the data's weight per code.
    #[arg(long, default_value_t = relight::calib::response::DEFAULT_LAMBDA)]
    pub lambda: f64,
}

/// `relight calib response`: the probe camera's response from a bracket
/// ([`relight::calib::response::recover`]), written as CSV and named in the calibration.
pub fn response(a: &ResponseArgs) -> anyhow::Result<relight::calib::response::ResponseCurve> {
    use relight::calib::response::{
        Exposure, MERGE_CODES, RecoverSettings, ResponseCurve, ambiguous_ratios, recover,
    };
    let times = a
        .times
        .as_ref()
        .map(|t| {
            t.iter()
                .map(|s| {
                    relight::io::bracket::parse_seconds(s).ok_or_else(|| {
                        anyhow::anyhow!("--times: {s:?} is not a positive time (seconds or 1/30)")
                    })
                })
                .collect::<anyhow::Result<Vec<f64>>>()
        })
        .transpose()?;
    let frames = relight::io::bracket::load_bracket(&a.dir, times.as_deref())?;
    let seconds: Vec<f64> = frames.iter().map(|f| f.seconds).collect();
    if let Some(w) = ambiguous_ratios(&seconds) {
        eprintln!("warning: {w}");
    }
    let exposures: Vec<Exposure<'_>> = frames
        .iter()
        .map(|f| Exposure {
            rgb: &f.rgb,
            seconds: f.seconds,
        })
        .collect();
    let curve = recover(
        &exposures,
        RecoverSettings {
            lambda: a.lambda,
            stride: 1,
        },
    )
    .with_context(|| format!("the bracket in {}", a.dir.display()))?;
    let out = a
        .output
        .clone()
        .unwrap_or_else(|| a.dir.join("response.csv"));
    curve.write_csv(&out)?;
    // How far from sRGB it is, over the codes a merge takes.
    let srgb = ResponseCurve::srgb();
    let off = MERGE_CODES
        .map(usize::from)
        .flat_map(|z| (0..3).map(move |c| (c, z)))
        .map(|(c, z)| (curve.linear[c][z] / srgb.linear[c][z] - 1.0).abs())
        .fold(0.0f32, f32::max);
    eprintln!(
        "recovered the response from {} exposures ({:.3e} to {:.3e} s); it differs from sRGB by \
         up to {:.1} % over codes {}-{}; wrote {}",
        frames.len(),
        seconds.iter().copied().fold(f64::INFINITY, f64::min),
        seconds.iter().copied().fold(0.0, f64::max),
        100.0 * off,
        MERGE_CODES.start(),
        MERGE_CODES.end(),
        out.display()
    );
    if let Some(calib) = &a.calib {
        let text = std::fs::read_to_string(calib)
            .with_context(|| format!("reading {}", calib.display()))?;
        let base = calib.parent().unwrap_or(std::path::Path::new("."));
        let rel = relative_to(&out, base);
        let doc = relight::config::TomlEdit::parse(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", calib.display()))?;
        let file = toml::Value::String(rel.display().to_string());
        let edited = if doc.get("response.file").is_some() {
            doc.set("response.file", file)
        } else {
            doc.add(
                "response",
                relight::edit::value(&format!("{{ file = {:?} }}", rel.display().to_string())),
            )
        }
        .map_err(|e| anyhow::anyhow!("{}: {e}", calib.display()))?;
        std::fs::write(calib, edited.text())
            .with_context(|| format!("writing {}", calib.display()))?;
        relight::calib::load_probe(calib)
            .with_context(|| format!("loading what was written, {}", calib.display()))?;
        eprintln!(
            "{}: [response] file = {:?}; recalibrate its [radiometry] scale (relight calib \
             radiometry), which was for the old curve",
            calib.display(),
            rel.display().to_string()
        );
    }
    Ok(curve)
}

/// `path` relative to the directory `base` where it lies under it, else absolute.
fn relative_to(path: &std::path::Path, base: &std::path::Path) -> PathBuf {
    let abs = |p: &std::path::Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (p, b) = (abs(path), abs(base));
    p.strip_prefix(&b)
        .map_or(p.clone(), std::path::Path::to_path_buf)
}

/// `relight calib`'s subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum CalibCommand {
    /// Draw the scene model's predictions on a camera frame — the object's silhouette, its
    /// shadow's outline under a light, the ground frame's axes — so that a wrong camera pose (or
    /// lens, or scene) shows at once as outlines that miss the frame's own edges.
    Check(CheckArgs),
    /// Fit the probe-to-camera radiometric scale per channel from frame pairs taken together:
    /// the camera's linear values on the real surfaces the bundle stores against the light the
    /// probe predicts there; prints the factors, the new `scale` for the probe calibration and
    /// the fit's residual.
    Radiometry(RadiometryArgs),
    /// The camera's pose from a printed checkerboard lying on the ground, through the pipeline's
    /// lens: prints the `[camera.pose]` that puts the ground at z = 0 in the board's frame
    /// (origin at its centre), and with -o writes the pipeline with it.
    Pose(super::pose::PoseArgs),
    /// Draw a checkerboard to print for `relight calib pose`.
    Board(super::pose::BoardArgs),
    /// The probe camera's response curve from bracketed exposures of a still scene
    /// (Debevec–Malik), written as CSV and, with --calib, named in the probe calibration's
    /// `[response]`: every 8-bit probe frame is then linearized through it, and bracketed probe
    /// sources merge through it.
    Response(ResponseArgs),
    /// The levelled probe's turn about the vertical from the sun: the turn that puts a modelled
    /// occluder's shadow, cast by the sun the probe sees, where the camera sees it; prints the
    /// turned `[orientation]`, and with -o writes the probe calibration with it.
    Probe(super::pose::ProbeArgs),
    /// A room's mesh from two probe frames taken at two known positions (paper §2.1): corner
    /// features matched where their rays meet, triangulated with their depth's uncertainty, a
    /// mesh over them; writes the OBJ for `[near] room` and, with --report, the points as JSON.
    Room(super::room::RoomArgs),
}

/// Run a `relight calib` subcommand.
pub fn run(c: &CalibCommand) -> anyhow::Result<()> {
    match c {
        CalibCommand::Check(a) => check(a),
        CalibCommand::Radiometry(a) => radiometry(a).map(|_| ()),
        CalibCommand::Pose(a) => super::pose::pose(a),
        CalibCommand::Board(a) => super::pose::board(a),
        CalibCommand::Response(a) => response(a).map(|_| ()),
        CalibCommand::Probe(a) => super::pose::probe(a),
        CalibCommand::Room(a) => super::room::run(a).map(|_| ()),
    }
}
