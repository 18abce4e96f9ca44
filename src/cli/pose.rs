//! `relight calib pose` (the camera's pose from a checkerboard on the ground), `relight calib
//! board` (the board to print) and `relight bench pose` (recovery against known poses).

use anyhow::Context;
use relight::calib::marker::Marker;
use relight::eval::pose::{PoseRow, cases, recover};
use std::path::{Path, PathBuf};

/// What `relight calib pose` was asked.
#[derive(Debug, clap::Args)]
pub struct PoseArgs {
    /// The pipeline whose camera (lens) took the frame.
    pub pipeline: PathBuf,
    /// The camera frame (PNG or JPEG, sRGB) with the board lying flat on the ground, all of it
    /// in view; or a directory of frames of the still camera (its PNG and JPEG files), for one
    /// pose averaged over them with its spread.
    pub frame: PathBuf,
    /// The board: `checker:COLSxROWS`, counted in squares (e.g. checker:9x6; one count even, one
    /// odd), or `apriltag:36h11:COLSxROWS`, a board of AprilTags (Kalibr's AprilGrid; found from
    /// any of its tags in view), or `apriltag:36h11` for one tag. `relight calib board` draws
    /// one to print.
    #[arg(long)]
    pub marker: String,
    /// Side of one printed square, or of a tag's black square, metres (measure the print).
    #[arg(long)]
    pub size: f64,
    /// Write a copy of the pipeline file with this `[camera.pose]` here (its scene frame is then
    /// the board's: origin at its centre, z up).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// What `relight calib board` was asked.
#[derive(Debug, clap::Args)]
pub struct BoardArgs {
    /// The board: `checker:COLSxROWS` squares, or `apriltag:36h11:COLSxROWS` tags.
    #[arg(long, default_value = "checker:9x6")]
    pub marker: String,
    /// Pixels per square (a checkerboard) or per tag cell (a tag's black square is 8 cells).
    #[arg(long, default_value_t = 200)]
    pub pixels: u32,
    /// Output PNG.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// What `relight bench pose` was asked.
#[derive(Debug, clap::Args)]
pub struct BenchPoseArgs {
    /// Write the rows as a JSON list here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also write each case's frame here as a PNG (`pose-SQUARE-DISTANCE-NOISE-BLUR.png`), to look
    /// at or to give `relight calib pose`.
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
}

/// `relight calib pose`.
pub fn pose(a: &PoseArgs) -> anyhow::Result<()> {
    let board = Marker::parse(&a.marker, a.size).map_err(anyhow::Error::msg)?;
    let p = relight::config::Pipeline::load(&a.pipeline)?;
    let found = if a.frame.is_dir() {
        pose_of_frames(&p, a, &board)?
    } else {
        let rgb = super::still::read_photo(&p, &a.frame, &a.pipeline)?;
        let (found, notes) = board.find(&rgb, &p.camera.lens).map_err(|e| {
            anyhow::anyhow!("{}: no {} board found: {e}", a.frame.display(), a.marker)
        })?;
        for n in notes {
            eprintln!("{}: {n}", a.frame.display());
        }
        found
    };
    let c = found.camera_position();
    eprintln!(
        "found {} ({} corners, RMS reprojection {:.3} px); the camera is at [{:.4}, {:.4}, \
         {:.4}] m in its frame, {:.3} m from its centre",
        board.describe(),
        found.corners,
        found.rms_px,
        c.x,
        c.y,
        c.z,
        c.length()
    );
    let toml = found.to_toml();
    print!("{toml}");
    if let Some(out) = &a.output {
        let text = std::fs::read_to_string(&a.pipeline)
            .with_context(|| format!("reading {}", a.pipeline.display()))?;
        let pose = relight::edit::value(&format!(
            "{{ {} }}",
            toml.lines().skip(1).collect::<Vec<_>>().join(", ")
        ));
        // A file with its own [camera.pose] gets it replaced; one that takes its camera from the
        // file it `extends` gets a [camera.pose] of its own (which replaces the base's whole).
        let doc = relight::config::TomlEdit::parse(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", a.pipeline.display()))?;
        let edited = if doc.get("camera.pose").is_some() {
            doc.set("camera.pose", pose)
                .map_err(|e| anyhow::anyhow!("{}: {e}", a.pipeline.display()))?
                .text()
        } else {
            format!("{}\n{toml}", text.trim_end())
        };
        std::fs::write(out, edited).with_context(|| format!("writing {}", out.display()))?;
        relight::config::Pipeline::load(out)
            .with_context(|| format!("loading what was written, {}", out.display()))?;
        eprintln!("wrote {} with this [camera.pose]", out.display());
    }
    Ok(())
}

/// The pose averaged over the PNG and JPEG frames in the directory `a.frame`, each frame's
/// outcome and the spread on stderr; frames without the board are named and left out.
fn pose_of_frames(
    p: &relight::config::Pipeline,
    a: &PoseArgs,
    board: &Marker,
) -> anyhow::Result<relight::calib::marker::MarkerPose> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(&a.frame)
        .with_context(|| format!("reading the directory {}", a.frame.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|f| {
            f.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                ["png", "jpg", "jpeg"]
                    .iter()
                    .any(|x| e.eq_ignore_ascii_case(x))
            })
        })
        .collect();
    files.sort();
    if files.is_empty() {
        anyhow::bail!(
            "{}: no PNG or JPEG frames in the directory",
            a.frame.display()
        );
    }
    let bar = super::progress::count("frames", files.len() as u64, "frames");
    let mut poses = Vec::new();
    let mut missed = Vec::new();
    for f in &files {
        let rgb = super::still::read_photo(p, f, &a.pipeline)?;
        match board.find(&rgb, &p.camera.lens) {
            Ok((pose, notes)) => {
                for n in notes {
                    bar.println(format!("{}: {n}", f.display()));
                }
                poses.push(pose);
            }
            Err(e) => missed.push(format!("{}: {e}", f.display())),
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    for m in &missed {
        eprintln!("left out {m}");
    }
    let Some(mean) = relight::calib::marker::mean_pose(&poses) else {
        anyhow::bail!(
            "{}: no {} board found in any of its {} frames",
            a.frame.display(),
            a.marker,
            files.len()
        );
    };
    eprintln!(
        "the board in {} of {} frames; their poses spread by {:.2} mm RMS (camera centre) and \
         {:.3}° at most (rotation) about the mean",
        mean.frames,
        files.len(),
        1e3 * mean.position_rms_m,
        mean.rotation_max_deg
    );
    Ok(mean.pose)
}

/// `relight calib board`.
pub fn board(a: &BoardArgs) -> anyhow::Result<()> {
    let board = Marker::parse(&a.marker, 0.01).map_err(anyhow::Error::msg)?;
    if !(8..=1000).contains(&a.pixels) {
        anyhow::bail!("--pixels {}: expected 8..=1000 pixels a square", a.pixels);
    }
    board
        .image(a.pixels)
        .map_err(anyhow::Error::msg)?
        .save(&a.output)
        .with_context(|| format!("writing {}", a.output.display()))?;
    let measure = match board {
        Marker::Checker(_) => "measure a printed square for --size",
        Marker::Tags(_) => "measure a printed tag's black square for --size",
    };
    eprintln!(
        "wrote {} with a white margin to {}; {measure}",
        board.describe(),
        a.output.display()
    );
    Ok(())
}

/// `relight bench pose`.
pub fn bench(a: &BenchPoseArgs) -> anyhow::Result<Vec<PoseRow>> {
    super::check::outputs(a.json.as_deref(), None)?;
    let dir = std::env::temp_dir().join(format!("relight-pose-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let cases = cases();
    let bar = super::progress::count("poses", cases.len() as u64, "frames");
    let rows: Vec<PoseRow> = cases
        .iter()
        .map(|c| {
            let r = recover(c, &dir);
            if let Some(out) = &a.frames {
                let (rgb, cam) = relight::eval::pose::render_case(c, &dir);
                let (w, h) = cam.size();
                let name = format!(
                    "pose-{:.3}-{:.2}-{}-{}.png",
                    c.square, c.distance, c.noise, c.blur_px
                );
                if let Err(e) = relight::image_io::write_png_bytes(&out.join(name), w, h, &rgb) {
                    eprintln!("{e}");
                }
            }
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "{:>8} {:>9} {:>6} {:>6} {:>8} {:>8} {:>10} {:>10}",
        "square", "distance", "noise", "blur", "corners", "rms px", "rot °", "pos mm"
    );
    for r in &rows {
        println!(
            "{:>8.3} {:>9.2} {:>6.1} {:>6.1} {:>8} {:>8.3} {:>10.4} {:>10.2}{}",
            r.case.square,
            r.case.distance,
            r.case.noise,
            r.case.blur_px,
            r.corners,
            r.rms_px,
            r.rotation_error_deg,
            r.position_error_mm,
            r.error
                .as_ref()
                .map_or(String::new(), |e| format!("  ({e})"))
        );
    }
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(rows)
}

/// What `relight calib probe` was asked.
#[derive(Debug, clap::Args)]
pub struct ProbeArgs {
    /// The pipeline: its camera (posed), its scene with a real occluder (`[[scene.proxy]]`), and
    /// its probe calibration (`[run] probe_calib`, or the demo probe's).
    pub pipeline: PathBuf,
    /// A camera frame (PNG or JPEG, sRGB) with the occluder's shadow from the sun on the ground.
    pub camera: PathBuf,
    /// The probe's frame taken with it (linear .exr, or 8-bit sRGB PNG/JPEG).
    pub probe: PathBuf,
    /// Write the probe calibration with the turned `[orientation]` here.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// `relight calib probe`: the levelled probe's turn about the vertical, from the sun.
pub fn probe(a: &ProbeArgs) -> anyhow::Result<()> {
    let p = relight::config::Pipeline::load(&a.pipeline)?;
    let calib = relight::assemble::probe_calib(&p)?;
    let frame =
        relight::color::decode_srgb8(&super::still::read_photo(&p, &a.camera, &a.pipeline)?);
    let probe = super::still::read_probe_image(&a.probe)?;
    if (probe.width, probe.height) != (calib.lens.width, calib.lens.height) {
        anyhow::bail!(
            "{} is {}x{}, but the probe calibration is {}x{}",
            a.probe.display(),
            probe.width,
            probe.height,
            calib.lens.width,
            calib.lens.height
        );
    }
    let linear: Vec<f32> = match &probe.data {
        relight::stream::ProbeData::Linear(v) => v.clone(),
        relight::stream::ProbeData::Srgb8(b) => relight::color::decode_srgb8(b)
            .into_iter()
            .flatten()
            .collect(),
    };
    let detector = relight::sun::SunDetector::new(&calib, relight::sun::SunRule::default());
    let sun = detector.detect(&linear).ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no sun (or lamp) found: the probe's azimuth is fitted to a dominant small source",
            a.probe.display()
        )
    })?;
    let fit = relight::sun::fit_probe_azimuth(&p.camera, &p.scene, &frame, sun.sun.direction)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.camera.display()))?;
    let turned = glam::DMat3::from_rotation_z(fit.degrees.to_radians()) * calib.to_scene;
    let axis = turned * glam::DVec3::Z;
    let up = turned * glam::DVec3::NEG_Y;
    eprintln!(
        "the sun {:.1}° above the horizon; turn the probe by {:+.2}° about the vertical: the \
         occluder's predicted shadow then overlaps the camera's by {:.0} % ({} shadow pixels \
         sampled)",
        sun.sun.direction.z.asin().to_degrees(),
        fit.degrees,
        100.0 * fit.iou,
        fit.shadow_pixels
    );
    let text = format!(
        "[orientation]\noptical_axis = [{:.6}, {:.6}, {:.6}]\nimage_up = [{:.6}, {:.6}, {:.6}]\n",
        axis.x, axis.y, axis.z, up.x, up.y, up.z
    );
    print!("{text}");
    if let Some(out) = &a.output {
        let source = match &p.file.run.probe_calib {
            Some(f) => {
                let f = p.path.parent().unwrap_or(Path::new(".")).join(f);
                std::fs::read_to_string(&f).with_context(|| format!("reading {}", f.display()))?
            }
            None => relight::calib::DEMO_PROBE.to_string(),
        };
        let v = |d: glam::DVec3| {
            toml::Value::Array(d.to_array().iter().map(|c| toml::Value::from(*c)).collect())
        };
        let edited = relight::config::TomlEdit::parse(&source)
            .and_then(|e| e.set("orientation.optical_axis", v(axis)))
            .and_then(|e| e.set("orientation.image_up", v(up)))
            .map_err(|e| anyhow::anyhow!("the probe calibration: {e}"))?;
        std::fs::write(out, edited.text()).with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {} with the turned [orientation]", out.display());
    }
    Ok(())
}
