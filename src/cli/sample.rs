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
