//! `relight scene sky NAME -o FILE.exr`: a procedural sky (or room) written as a lat-long HDR
//! map, in the layout `--env` / `--sky file.exr` read ([`relight::env::LatLongEnv`]): texel
//! `(u, v)` of `W × W/2` looks at elevation `β = π/2 − π(v + ½)/H`, azimuth `φ = π − 2π(u + ½)/W`.
//! Each texel is the solid-angle-weighted mean of `k × k` directions over it, so a sun a few
//! texels wide keeps its power to a few percent; the map has no disks of its own, as a
//! downloaded HDRI has none.

use glam::DVec3;
use rayon::prelude::*;
use relight::env::{LatLongEnv, open_environment};
use std::path::Path;

/// Write `name` as a `width × width/2` map with `k²` directions per texel.
pub fn run(name: &str, output: &Path, width: u32, k: u32) -> anyhow::Result<()> {
    if !(16..=16_384).contains(&width) || !width.is_multiple_of(2) {
        anyhow::bail!("--width {width}: expected an even width in 16..=16384");
    }
    if !(1..=16).contains(&k) {
        anyhow::bail!("--supersample {k}: expected 1..=16 directions a side per texel");
    }
    let env = open_environment(name)?;
    let (w, h) = (width as usize, width as usize / 2);
    let texels: Vec<[f32; 3]> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            let (mut sum, mut weight) = (DVec3::ZERO, 0.0);
            for a in 0..k {
                for b in 0..k {
                    let du = (f64::from(a) + 0.5) / f64::from(k);
                    let dv = (f64::from(b) + 0.5) / f64::from(k);
                    let d = LatLongEnv::direction(u + du, v + dv, w, h);
                    // cos β: the texel's solid angle shrinks towards the poles.
                    let cos_beta = (1.0 - d.z * d.z).max(0.0).sqrt();
                    sum += env.radiance(d) * cos_beta;
                    weight += cos_beta;
                }
            }
            (sum / weight.max(f64::MIN_POSITIVE)).as_vec3().to_array()
        })
        .collect();
    relight::image_io::write_exr_layers(output, width, width / 2, &[("rgb", &texels)])?;
    eprintln!(
        "wrote {name} as a {w}x{h} lat-long map to {}",
        output.display()
    );
    Ok(())
}
