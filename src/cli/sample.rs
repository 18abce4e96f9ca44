//! `relight sample plan`: the light directions and quadrature weights of the sampling theorem for
//! an object's harmonic images (paper §4).

use anyhow::Context;
use relight::harmonics::{SamplingPlan, harmonic_count};
use std::path::PathBuf;

/// What `relight sample plan` was asked.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Band `B`: harmonic images for every `l < B` (`B²` of them). 1 to 64.
    #[arg(long)]
    pub band: u32,
    /// Also write the plan (every sample's elevation, azimuth, direction and weight) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Print the plan.
pub fn plan(args: &PlanArgs) -> anyhow::Result<()> {
    if !(1..=64).contains(&args.band) {
        anyhow::bail!(
            "--band {}: expected a band in 1..=64 (harmonics l < B; B = 16 already takes 1024 images)",
            args.band
        );
    }
    let plan = SamplingPlan::driscoll_healy(args.band);
    println!(
        "band {}: {} harmonic images from {} images — {} elevations × {} azimuths",
        plan.band,
        harmonic_count(plan.band),
        plan.images(),
        plan.elevations,
        plan.azimuths
    );
    println!(
        "grid: Driscoll–Healy equiangular sampling theorem (θ_j = π(2j+1)/(4B) from the zenith, \
         φ_k = 2πk/(2B)); weights: Fejér's first rule in cos θ times 2π/(2B), exact for every \
         product of two harmonics with l < B"
    );
    println!("a light array on an arc at the elevations, rotated on a turntable by the azimuths:");
    println!(
        "{:>6} {:>14} {:>12} {:>14}",
        "image", "elevation deg", "azimuth deg", "weight sr"
    );
    for (i, s) in plan.samples.iter().enumerate() {
        println!(
            "{i:>6} {:>14.4} {:>12.4} {:>14.8}",
            s.elevation_deg, s.azimuth_deg, s.weight
        );
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&plan)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// What `relight sample rig` was asked.
#[derive(Debug, clap::Args)]
pub struct RigArgs {
    /// The pipeline whose camera, scene and object the rig photographs.
    pub pipeline: PathBuf,
    /// Band `B` of the plan (4B² images).
    #[arg(long)]
    pub band: u32,
    /// Output directory: `rig_NNNN.exr` in the plan's order, and `plan.json`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Extended sources instead of point lights: uniform caps of this radius, degrees.
    #[arg(long, value_name = "DEG")]
    pub els_radius_deg: Option<f64>,
}

/// What `relight sample harmonics` was asked.
#[derive(Debug, clap::Args)]
pub struct HarmonicsArgs {
    /// The images, in the plan's order (linear EXR): files, or one directory whose `.exr` files
    /// sorted by name are taken.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Band `B` of the plan the images were taken on (4B² images).
    #[arg(long)]
    pub band: u32,
    /// The images were taken under extended sources, uniform caps of this radius (degrees): their
    /// Funk–Hecke eigenvalues are divided out.
    #[arg(long, value_name = "DEG")]
    pub els_radius_deg: Option<f64>,
    /// Output: an EXR with one layer per harmonic image, `H_l_m` (l < B, |m| ≤ l).
    #[arg(short, long)]
    pub output: PathBuf,
}

fn check_band(band: u32) -> anyhow::Result<()> {
    // The largest band `[object] harmonics` reads.
    let max = relight::harmonics::object::MAX_BAND;
    if !(1..=max).contains(&band) {
        anyhow::bail!("--band {band}: expected a band in 1..={max}");
    }
    Ok(())
}

fn check_radius(r: Option<f64>) -> anyhow::Result<Option<f64>> {
    match r {
        Some(d) if !(d > 0.0 && d < 90.0) => {
            anyhow::bail!("--els-radius-deg {d}: expected a cap radius in (0, 90) degrees")
        }
        r => Ok(r.map(f64::to_radians)),
    }
}

/// Render the simulated rig's images.
pub fn rig(args: &RigArgs) -> anyhow::Result<()> {
    check_band(args.band)?;
    let radius = check_radius(args.els_radius_deg)?;
    let p = relight::config::Pipeline::load(&args.pipeline)?;
    let plan = SamplingPlan::driscoll_healy(args.band);
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let (w, h) = p.camera.size();
    // The object's pixels only (zero elsewhere): the floor's would be the rig's, not the scene's.
    let pixels = relight::eval::rig::Rig::object_pixels(&p.camera, &p.scene);
    let rig = relight::eval::rig::Rig::new(&p.camera, &p.scene, &pixels);
    let bar = super::progress::count("rig", plan.images() as u64, "images");
    let mut img = vec![[0.0f32; 3]; (w * h) as usize];
    for (i, s) in plan.samples.iter().enumerate() {
        let d = glam::DVec3::from_array(s.direction);
        let object = match radius {
            Some(r) => rig.els_image(d, r, 4),
            None => rig.point_image(d),
        };
        for (&px, v) in pixels.iter().zip(object) {
            img[px as usize] = v;
        }
        relight::image_io::write_exr_layers(
            &args.output.join(format!("rig_{i:04}.exr")),
            w,
            h,
            &[("rgb", &img)],
        )?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    std::fs::write(
        args.output.join("plan.json"),
        serde_json::to_string_pretty(&plan)?,
    )?;
    eprintln!(
        "wrote {} images ({}) to {}",
        plan.images(),
        radius.map_or("point lights".to_string(), |r| format!(
            "caps of {:.2}°",
            r.to_degrees()
        )),
        args.output.display()
    );
    Ok(())
}

/// Harmonic images from images taken on the plan.
pub fn harmonics(args: &HarmonicsArgs) -> anyhow::Result<()> {
    check_band(args.band)?;
    let radius = check_radius(args.els_radius_deg)?;
    let plan = SamplingPlan::driscoll_healy(args.band);
    let files: Vec<PathBuf> = match args.images.as_slice() {
        [dir] if dir.is_dir() => {
            let mut f: Vec<PathBuf> = std::fs::read_dir(dir)
                .with_context(|| format!("reading {}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("exr")))
                .collect();
            f.sort();
            f
        }
        list => list.to_vec(),
    };
    if files.len() != plan.images() {
        anyhow::bail!(
            "{} images given, but the plan of band {} takes {} ({} elevations × {} azimuths; \
             `relight sample plan --band {}` lists them)",
            files.len(),
            args.band,
            plan.images(),
            plan.elevations,
            plan.azimuths,
            args.band
        );
    }
    // Two passes over the files, one image in memory at a time: first which pixels any image
    // lights (a rig's images are zero off the object), then the plan's sums over those pixels.
    let mut size = None;
    let mut lit: Vec<bool> = Vec::new();
    let bar = super::progress::count("scan", files.len() as u64, "images");
    for f in &files {
        let (w, h, px) = relight::image_io::read_exr_rgb(f)
            .map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
        match size {
            None => {
                size = Some((w, h));
                lit = vec![false; w * h];
            }
            Some(s) if s != (w, h) => anyhow::bail!(
                "{} is {w}x{h}, the first image {}x{}: every image must have one size",
                f.display(),
                s.0,
                s.1
            ),
            _ => {}
        }
        for (l, p) in lit.iter_mut().zip(&px) {
            *l |= p.iter().any(|&v| v != 0.0);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let pixels: Vec<u32> = (0..lit.len() as u32).filter(|&i| lit[i as usize]).collect();
    let eigen = match radius {
        Some(r) => relight::harmonics::samples::cap_eigenvalues(r, args.band),
        None => vec![1.0; args.band as usize],
    };
    let mut sums = relight::harmonics::samples::HarmonicSums::new(args.band, pixels.len(), &eigen);
    let bar = super::progress::count("sum", files.len() as u64, "images");
    for (f, sample) in files.iter().zip(&plan.samples) {
        let (_, _, px) = relight::image_io::read_exr_rgb(f)
            .map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
        let picked: Vec<[f32; 3]> = pixels.iter().map(|&i| px[i as usize]).collect();
        sums.add(sample, &picked);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let h = sums.finish();
    let (w, ht) = size.unwrap_or((0, 0));
    let mut names = Vec::new();
    let mut layers: Vec<Vec<[f32; 3]>> = Vec::new();
    for l in 0..args.band {
        for m in -(l as i32)..=(l as i32) {
            names.push(format!("H_{l}_{m}"));
            layers.push(
                h[relight::harmonics::sh_index(l, m)]
                    .iter()
                    .map(|v| v.map(|x| x as f32))
                    .collect(),
            );
        }
    }
    let refs: Vec<(&str, &[[f32; 3]])> = names
        .iter()
        .zip(&layers)
        .map(|(n, l)| (n.as_str(), l.as_slice()))
        .collect();
    relight::image_io::write_exr_layers_at(&args.output, w as u32, ht as u32, &pixels, &refs)?;
    eprintln!(
        "wrote {} harmonic images ({w}x{ht}) to {}",
        names.len(),
        args.output.display()
    );
    Ok(())
}
