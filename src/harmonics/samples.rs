//! Harmonic images from images taken on a sampling plan (paper §4), for a real rig's captures or
//! the simulated rig's (`eval::rig`): `H_lm = Σ_s w_s Y_lm(ω_s) I_s / λ_l`, with `λ_l`
//! the Funk–Hecke eigenvalues of an extended source's cap (all 1 for point lights), and the
//! relighting `Σ_lm L_lm H_lm`.

use super::{SamplingPlan, harmonic_count, real_sh};
use glam::DVec3;
use std::f64::consts::TAU;

/// Funk–Hecke eigenvalues `λ_l`, `l < band`, of the normalized cap of radius `radius`.
pub fn cap_eigenvalues(radius: f64, band: u32) -> Vec<f64> {
    let x = radius.cos();
    let omega = TAU * (1.0 - x);
    // P_0 … P_band at x.
    let mut p = vec![1.0, x];
    for l in 1..band as usize {
        let lf = l as f64;
        let next = ((2.0 * lf + 1.0) * x * p[l] - lf * p[l - 1]) / (lf + 1.0);
        p.push(next);
    }
    (0..band as usize)
        .map(|l| {
            if l == 0 {
                1.0
            } else {
                TAU / omega * (p[l - 1] - p[l + 1]) / (2 * l + 1) as f64
            }
        })
        .collect()
}

/// `H_lm` per pixel (`[h][pixel]`, RGB) from images at the plan's samples: `Σ_s w_s Y_lm(ω_s)
/// I_s / λ_l` (`eigenvalues` all 1 for point lights).
///
/// # Panics
/// If there is not one image per sample, or fewer eigenvalues than bands.
pub fn harmonic_images(
    plan: &SamplingPlan,
    images: &[Vec<[f32; 3]>],
    eigenvalues: &[f64],
) -> Vec<Vec<[f64; 3]>> {
    assert_eq!(images.len(), plan.samples.len(), "one image per sample");
    let pixels = images.first().map_or(0, Vec::len);
    let mut sums = HarmonicSums::new(plan.band, pixels, eigenvalues);
    for (s, img) in plan.samples.iter().zip(images) {
        sums.add(s, img);
    }
    sums.finish()
}

/// [`harmonic_images`] one image at a time, so that a plan's images need not all be held.
pub struct HarmonicSums {
    band: u32,
    eigenvalues: Vec<f64>,
    out: Vec<Vec<[f64; 3]>>,
    y: Vec<f64>,
}

impl HarmonicSums {
    /// Empty sums of band `band` over `pixels` pixels.
    ///
    /// # Panics
    /// If there are fewer eigenvalues than bands.
    pub fn new(band: u32, pixels: usize, eigenvalues: &[f64]) -> Self {
        assert!(eigenvalues.len() >= band as usize);
        Self {
            band,
            eigenvalues: eigenvalues.to_vec(),
            out: vec![vec![[0.0f64; 3]; pixels]; harmonic_count(band)],
            y: Vec::new(),
        }
    }

    /// Add the image taken at `sample`: `w_s Y_lm(ω_s) I_s / λ_l` to each `H_lm`.
    ///
    /// # Panics
    /// If the image has another pixel count.
    pub fn add(&mut self, sample: &crate::harmonics::plan::LightSample, img: &[[f32; 3]]) {
        real_sh(self.band, DVec3::from_array(sample.direction), &mut self.y);
        for (k, hk) in self.out.iter_mut().enumerate() {
            assert_eq!(hk.len(), img.len(), "one image size");
            let l = (k as f64).sqrt().floor() as usize;
            let c = sample.weight * self.y[k] / self.eigenvalues[l];
            if c == 0.0 {
                continue;
            }
            for (o, v) in hk.iter_mut().zip(img) {
                for ch in 0..3 {
                    o[ch] += c * f64::from(v[ch]);
                }
            }
        }
    }

    /// The harmonic images, `[h][pixel]`.
    pub fn finish(self) -> Vec<Vec<[f64; 3]>> {
        self.out
    }
}

/// Relight: `Σ_lm L_lm H_lm` per pixel.
pub fn relight(h: &[Vec<[f64; 3]>], l: &[DVec3]) -> Vec<[f32; 3]> {
    let pixels = h.first().map_or(0, Vec::len);
    (0..pixels)
        .map(|p| {
            let mut v = DVec3::ZERO;
            for (hk, lk) in h.iter().zip(l) {
                v += DVec3::from_array(hk[p]) * *lk;
            }
            v.as_vec3().to_array()
        })
        .collect()
}
