//! `relight calib room`: a room's mesh from two probe frames taken at two known positions
//! (paper §2.1), written as an OBJ for the pipeline's `[near] room`, with a report of what was
//! found and refused.

use relight::near::{Patch, Room, StereoSettings, View, mesh_from_points, room_points};
use serde::Serialize;
use std::path::PathBuf;

/// What `relight calib room` was asked.
#[derive(Debug, clap::Args)]
pub struct RoomArgs {
    /// The pipeline: its probe calibration (`[run] probe_calib`, or the demo probe's) and, for
    /// the first view's position, its `[near] probe-position` unless `--at` gives it.
    pub pipeline: PathBuf,
    /// The first probe frame (linear .exr, or 8-bit sRGB PNG/JPEG).
    pub probe_a: PathBuf,
    /// The second probe frame, taken after moving the probe by `--baseline`.
    pub probe_b: PathBuf,
    /// How far the probe moved between the two frames, x,y,z in the scene frame (m): at least a
    /// tenth of the room's size, across the directions that matter (the lamps).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub baseline: Vec<f64>,
    /// Where the probe stood for the first frame, x,y,z (m); default the pipeline's `[near]
    /// probe-position`.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub at: Option<Vec<f64>>,
    /// Write the mesh here (OBJ; its triangles carry no emission: a run measures it).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Write the points and counts as JSON.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// The second frame's probe calibration (a probe TOML, as `[run] probe_calib` names): for a
    /// second probe, or the probe set down turned; default the pipeline's probe, as for the first.
    #[arg(long, value_name = "FILE")]
    pub calib_b: Option<PathBuf>,
}

/// The report of `relight calib room`.
#[derive(Debug, Serialize)]
pub struct RoomReport {
    /// Corners found in each view.
    pub corners: [usize; 2],
    /// Points triangulated and kept.
    pub points: usize,
    /// Corners of the first view without a match.
    pub unmatched: usize,
    /// Matches refused as ambiguous, not mutual, too uncertain in depth, or off their
    /// neighbours' depth.
    pub refused: [usize; 4],
    /// The median and largest depth uncertainty σ of the kept points (m).
    pub sigma_m: [f64; 2],
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Each kept point: position (m), σ (m), the rays' gap (m), correlation.
    pub point_list: Vec<([f64; 3], f64, f64, f64)>,
}

/// Run `relight calib room`.
pub fn run(a: &RoomArgs) -> anyhow::Result<RoomReport> {
    super::check::outputs(a.report.as_deref(), None)?;
    for (name, v) in [("--baseline", Some(&a.baseline)), ("--at", a.at.as_ref())] {
        if let Some(v) = v
            && v.len() != 3
        {
            anyhow::bail!("{name} {v:?}: expected x,y,z (three numbers, metres)");
        }
    }
    let p = relight::config::Pipeline::load(&a.pipeline)?;
    let calib = relight::assemble::probe_calib(&p)?;
    let first = match (&a.at, &p.file.near) {
        (Some(v), _) => glam::DVec3::new(v[0], v[1], v[2]),
        (None, Some(n)) => n.probe_at(),
        (None, None) => anyhow::bail!(
            "{} has no [near] probe-position: give where the first frame was taken with --at x,y,z",
            a.pipeline.display()
        ),
    };
    let step = glam::DVec3::new(a.baseline[0], a.baseline[1], a.baseline[2]);
    if !first.is_finite() || !step.is_finite() {
        anyhow::bail!("--at {first} / --baseline {step}: expected finite coordinates (m)");
    }
    let calib_b = match &a.calib_b {
        Some(f) => relight::calib::load_probe(f)?,
        None => calib.clone(),
    };
    let read = |f: &PathBuf, calib: &relight::calib::ProbeCalib| -> anyhow::Result<Vec<f32>> {
        let img = super::still::read_probe_image(f)?;
        if (img.width, img.height) != (calib.lens.width, calib.lens.height) {
            anyhow::bail!(
                "{} is {}x{}, but its probe calibration is {}x{}",
                f.display(),
                img.width,
                img.height,
                calib.lens.width,
                calib.lens.height
            );
        }
        Ok(match img.data {
            relight::stream::ProbeData::Linear(v) => v,
            relight::stream::ProbeData::Srgb8(b) => relight::color::decode_srgb8(&b)
                .into_iter()
                .flatten()
                .collect(),
        })
    };
    let (fa, fb) = (read(&a.probe_a, &calib)?, read(&a.probe_b, &calib_b)?);
    let s = StereoSettings::default();
    let rep = room_points(
        View {
            frame: &fa,
            lens: &calib.lens,
            position: first,
            to_scene: calib.to_scene,
        },
        View {
            frame: &fb,
            lens: &calib_b.lens,
            position: first + step,
            to_scene: calib_b.to_scene,
        },
        &s,
    )?;
    let mesh: Vec<Patch> = mesh_from_points(&rep.points, first, &s);
    if mesh.is_empty() {
        anyhow::bail!(
            "{} and {}: {} corners / {} corners, {} points matched: too few for a mesh (textured \
             walls give corners; a wider baseline gives depth)",
            a.probe_a.display(),
            a.probe_b.display(),
            rep.corners[0],
            rep.corners[1],
            rep.points.len()
        );
    }
    let names = vec!["reconstructed".to_string(); mesh.len()];
    Room {
        patches: mesh.clone(),
        names,
    }
    .write(&a.output)?;
    let mut sigmas: Vec<f64> = rep.points.iter().map(|p| p.sigma).collect();
    sigmas.sort_by(f64::total_cmp);
    let report = RoomReport {
        corners: rep.corners,
        points: rep.points.len(),
        unmatched: rep.unmatched,
        refused: [
            rep.ambiguous,
            rep.not_mutual,
            rep.uncertain,
            rep.inconsistent,
        ],
        sigma_m: [
            sigmas.get(sigmas.len() / 2).copied().unwrap_or(0.0),
            sigmas.last().copied().unwrap_or(0.0),
        ],
        triangles: mesh.len(),
        point_list: rep
            .points
            .iter()
            .map(|p| (p.position.to_array(), p.sigma, p.gap, p.ncc))
            .collect(),
    };
    println!(
        "corners {} / {}; {} points (unmatched {}, refused: {} ambiguous, {} not mutual, {} \
         uncertain in depth, {} off their neighbours' depth); depth σ median {:.3} m, largest \
         {:.3} m; {} triangles -> {}",
        report.corners[0],
        report.corners[1],
        report.points,
        report.unmatched,
        report.refused[0],
        report.refused[1],
        report.refused[2],
        report.refused[3],
        report.sigma_m[0],
        report.sigma_m[1],
        report.triangles,
        a.output.display()
    );
    if let Some(r) = &a.report {
        super::check::write_json(r, &report)?;
        eprintln!("wrote {}", r.display());
    }
    Ok(report)
}
