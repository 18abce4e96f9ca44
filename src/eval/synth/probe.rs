//! Rendering a probe frame: what the calibrated fisheye sees of an environment.
//!
//! Each pixel's value is the mean radiance over its footprint: the smooth part of the environment
//! on a `k × k` grid of sub-pixel directions, plus the sun and lamp disks spread exactly over the
//! pixels they cover (their energy is kept however small they are against a pixel).

use crate::calib::ProbeCalib;
use crate::env::Environment;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

/// Samples spread over the sun disk.
const SUN_SAMPLES: u32 = 4096;

/// Linear RGB probe frame (row-major, interleaved), `supersample²` directions per pixel.
pub fn render_probe(env: &dyn Environment, calib: &ProbeCalib, supersample: u32) -> Vec<f32> {
    let lens = &calib.lens;
    let (w, h) = (lens.width as usize, lens.height as usize);
    let to_probe = calib.to_scene.transpose();
    let mut out = footprint_means(calib, supersample, |d| env.radiance_without_disks(d));
    for sun in env.disks() {
        let side = f64::from(SUN_SAMPLES).sqrt() as u32;
        let energy = sun.radiance * (sun.solid_angle() / f64::from(side * side));
        for d in sun.disk_samples(side) {
            let Some(px) = lens.project(to_probe * d) else {
                continue;
            };
            let (x, y) = (px.x.floor(), px.y.floor());
            if x < 0.0 || y < 0.0 || x >= w as f64 || y >= h as f64 {
                continue;
            }
            let omega = lens.pixel_solid_angle(x as u32, y as u32);
            if omega <= 0.0 {
                continue;
            }
            let i = 3 * (y as usize * w + x as usize);
            let add = energy / omega;
            out[i] += add.x as f32;
            out[i + 1] += add.y as f32;
            out[i + 2] += add.z as f32;
        }
    }
    out
}

/// Each probe pixel's mean of `radiance(d)` (scene-frame directions) over `supersample²`
/// sub-pixel directions of its footprint; linear RGB, row-major, interleaved.
fn footprint_means(
    calib: &ProbeCalib,
    supersample: u32,
    radiance: impl Fn(DVec3) -> DVec3 + Sync,
) -> Vec<f32> {
    let lens = &calib.lens;
    let (w, h) = (lens.width as usize, lens.height as usize);
    let k = supersample.max(1);
    let radiance = &radiance;
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).flat_map(move |x| {
                let mut sum = DVec3::ZERO;
                let mut n = 0.0;
                for a in 0..k {
                    for b in 0..k {
                        let px = DVec2::new(
                            x as f64 + (f64::from(b) + 0.5) / f64::from(k),
                            y as f64 + (f64::from(a) + 0.5) / f64::from(k),
                        );
                        if let Some(d) = lens.unproject(px) {
                            sum += radiance(calib.to_scene * d);
                            n += 1.0;
                        }
                    }
                }
                let v = if n > 0.0 { sum / n } else { DVec3::ZERO };
                [v.x as f32, v.y as f32, v.z as f32]
            })
        })
        .collect()
}

/// What a probe standing at `position` (scene frame) in a room of near `patches` sees: on each
/// sub-pixel ray the radiance of the first patch it meets ([`crate::near::first_patch`]), else
/// `env` beyond them (without its disks: a room's lamps are patches). Linear RGB, row-major,
/// interleaved, `supersample²` directions per pixel.
pub fn render_probe_near(
    env: &dyn Environment,
    patches: &[crate::near::Patch],
    calib: &ProbeCalib,
    position: DVec3,
    supersample: u32,
) -> Vec<f32> {
    footprint_means(calib, supersample, |d| {
        match crate::near::first_patch(patches, position, d.normalize()) {
            Some((i, _)) => patches[i].radiance,
            None => env.radiance_without_disks(d),
        }
    })
}
