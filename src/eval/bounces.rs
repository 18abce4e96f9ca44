//! What interreflection buys (`relight bench bounces`): bundles baked with 0, 1, 2 … bounces,
//! each blended with the sky's own cell radiances (no probe, so the light model's only error is
//! what the bundle leaves out) and scored against the truth renderer with more bounces
//! ([`crate::eval::truth::render_with_bounces`]) by [`crate::eval::accuracy`].

use crate::blend::{BlendSums, tiled::blend_into};
use crate::bundle::Bundle;
use crate::dome::Dome;
use crate::env::{Environment, WithoutDisks, supersampled_means};
use crate::eval::accuracy::SHADOW_LEVEL;
use crate::eval::accuracy::{Accuracy, accuracy};
use crate::eval::truth::TruthImages;
use glam::Vec3;
use serde::Serialize;
use std::time::Instant;

/// One bundle under one sky.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BounceRow {
    /// The sky.
    pub sky: String,
    /// The light: `sky` (the sky itself, disks and all), `cells` (the sky's mean over each
    /// cell, constant within it: what the bundle can represent exactly, so that only the
    /// transport differs from the truth), or `sun` (the sky itself, its disks blended as
    /// sources of their own with their bounced light, `[run] sun`).
    pub light: String,
    /// The bundle's sources: `400` (a flat dome of 400 cells) or `100x8²` (a nested one: 100
    /// coarse cells split 8 × 8, with bounces its bounced light on the coarse cells).
    pub dome: String,
    /// Bounces the bundle was baked with.
    pub bounces: u32,
    /// Paths per pixel of its bounces (`[bake] bounce_samples`; 0 without bounces).
    pub bounce_samples: u32,
    /// `[bake] bounce_basis`: the relative residual its bounce sources were compressed to (0:
    /// one per coarse cell).
    pub bounce_basis: f32,
    /// Bounce sources the bundle stores and an update blends (a nested dome's; 0 on a flat one,
    /// whose cells carry their bounced light).
    pub bounce_frames: usize,
    /// Bounces of the truth it is scored against.
    pub truth_bounces: u32,
    /// Relative RMSE of object radiance.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the floor's ratio `I_o/I_s` against the truth's, over one set of pixels
    /// for every bundle of a light: where the truth's ratio or any bundle's is off 1 by over 1 %
    /// ([`ratio_error`]).
    pub rel_rmse_shadow: f64,
    /// Largest ratio error.
    pub max_shadow_error: f64,
    /// Pixels the ratio was scored on.
    pub shadow_pixels: usize,
    /// Largest ratio the blend gives on the floor (> 1: light the object reflects onto it).
    pub max_ratio: f64,
    /// Bake time, seconds (as the bundle records it).
    pub bake_seconds: f64,
    /// Bundle size, bytes.
    pub bundle_bytes: u64,
    /// Median time of a blend of every cell, ms.
    pub blend_ms: f64,
    /// The bake's own noise (bounces ≥ 1): relative RMS difference of the object's radiance between
    /// two bakes with different seeds, over √2 (one bake's noise).
    pub bake_noise_object: Option<f64>,
    /// The same for the floor's ratio, where it is off 1 by over 1 %, relative to the ratio.
    pub bake_noise_shadow: Option<f64>,
}

/// One bake's noise from two bakes `a`, `b` of the same scene with different seeds, blended with
/// `r`: (object, ratio) relative RMS differences over √2, per pixel both bundles store.
pub fn bake_noise(a: &Bundle, b: &Bundle, r: &[Vec3]) -> (f64, f64) {
    let blend = |x: &Bundle| {
        let (w, kept) = crate::light::every_source(x, r);
        let mut sums = BlendSums::default();
        blend_into(x, &w, &kept, &mut sums);
        sums
    };
    let (sa, sb) = (blend(a), blend(b));
    let lum = |v: &[f32; 3]| f64::from(crate::color::luminance(Vec3::from(*v)));
    let object = |x: &Bundle, s: &BlendSums| -> std::collections::HashMap<u32, f64> {
        x.region()
            .object
            .pixels
            .iter()
            .zip(&s.object)
            .map(|(&p, v)| (p, lum(v)))
            .collect()
    };
    let ratio = |x: &Bundle, s: &BlendSums| -> std::collections::HashMap<u32, f64> {
        x.region()
            .influence
            .pixels
            .iter()
            .zip(s.shadow.iter().zip(&s.unshadowed))
            .map(|(&p, (d, u))| {
                (
                    p,
                    f64::from(crate::composite::shadow_ratio(lum(d) as f32, lum(u) as f32)),
                )
            })
            .collect()
    };
    let rel = |ma: &std::collections::HashMap<u32, f64>,
               mb: &std::collections::HashMap<u32, f64>,
               only_changed: bool| {
        let (mut num, mut den) = (0.0, 0.0);
        for (p, va) in ma {
            let Some(vb) = mb.get(p) else { continue };
            if only_changed && (va - 1.0).abs() <= 0.01 && (vb - 1.0).abs() <= 0.01 {
                continue;
            }
            num += (va - vb).powi(2);
            den += va * va;
        }
        if den > 0.0 {
            (num / den / 2.0).sqrt()
        } else {
            0.0
        }
    };
    (
        rel(&object(a, &sa), &object(b, &sb), false),
        rel(&ratio(a, &sa), &ratio(b, &sb), true),
    )
}

/// The sky's mean radiance over each cell of `dome`: the sky without its disks by 8 × 8
/// supersampling, plus each disk's power (`L·ΔΩ_disk`) spread over the cell holding its centre;
/// an environment without disks by its own [`Environment::cell_means`] (a lat-long map's exact
/// texel overlaps: 64 point samples of a 10° cell miss a sun a few texels wide, or count it
/// several times over). In the truth's units, so that `Σ r_i T_i` is the radiance the truth
/// renders, up to the light model's error.
pub fn cell_radiance(env: &dyn Environment, dome: &Dome) -> Vec<Vec3> {
    if env.disks().is_empty() {
        return env
            .cell_means(dome.partition())
            .into_iter()
            .map(|m| m.as_vec3())
            .collect();
    }
    let mut means = supersampled_means(&WithoutDisks(env), dome.partition(), 8);
    let omega = dome.partition().cell_solid_angle();
    for disk in env.disks() {
        if let Some(i) = dome.partition().cell_of(disk.direction) {
            means[i as usize] += disk.radiance * (disk.solid_angle() / omega);
        }
    }
    means.into_iter().map(|m| m.as_vec3()).collect()
}

/// Blend every source of `bundle` with `r` (on [`crate::light::sampling_dome`]; a nested bundle's
/// finest level, [`crate::light::every_source`]) (timed: median of `repeats`, ms) and score it.
pub fn score(
    bundle: &Bundle,
    r: &[Vec3],
    truth: &TruthImages,
    repeats: usize,
) -> (Accuracy, f64, BlendSums) {
    let (w, kept) = crate::light::every_source(bundle, r);
    let mut sums = BlendSums::default();
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        blend_into(bundle, &w, &kept, &mut sums);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    (accuracy(bundle, &sums, truth), times[times.len() / 2], sums)
}

/// The floor's ratio `1 − lum(D)/lum(S)` of a blend, per raster pixel: 1 outside the bundle's
/// influence region (the composite keeps the camera there).
pub fn ratio_map(bundle: &Bundle, sums: &BlendSums) -> Vec<f32> {
    let mut out = vec![1.0f32; bundle.class_map().len()];
    for (k, &p) in bundle.region().influence.pixels.iter().enumerate() {
        out[p as usize] = crate::composite::shadow_ratio(
            crate::color::luminance(Vec3::from(sums.shadow[k])),
            crate::color::luminance(Vec3::from(sums.unshadowed[k])),
        );
    }
    out
}

/// The truth's floor ratio `lum(with)/lum(without)` per pixel; 1 where the object covers the
/// pixel or nothing is lit.
pub fn truth_ratio(truth: &TruthImages, bundle: &Bundle) -> Vec<f32> {
    let object = crate::bundle::PixelClass::Object as u8;
    truth
        .with_object
        .iter()
        .zip(&truth.without_object)
        .zip(bundle.class_map())
        .map(|((w, wo), &c)| {
            let (w, wo) = (
                crate::color::luminance(Vec3::from(*w)),
                crate::color::luminance(Vec3::from(*wo)),
            );
            if c == object || wo <= 0.0 {
                1.0
            } else {
                (w / wo).clamp(0.0, crate::composite::MAX_GAIN)
            }
        })
        .collect()
}

/// `(relative RMSE, largest error, pixels)` of `estimate` against `truth` (raster ratio maps)
/// over the pixels of `mask`.
pub fn ratio_error(estimate: &[f32], truth: &[f32], mask: &[bool]) -> (f64, f64, usize) {
    let (mut num, mut den, mut max, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for ((e, t), m) in estimate.iter().zip(truth).zip(mask) {
        if *m {
            let d = f64::from(e - t);
            num += d * d;
            den += f64::from(*t) * f64::from(*t);
            max = max.max(d.abs());
            n += 1;
        }
    }
    (if den > 0.0 { (num / den).sqrt() } else { 0.0 }, max, n)
}

/// A bundle of the bench: (bounces, paths a pixel, bounce basis residual, its pipeline and bundle).
pub type Baked = (
    u32,
    u32,
    f32,
    (crate::config::Pipeline, crate::bundle::Bundle),
);

/// A bundle's blend under one light: its accuracy, its blend's time and the sums.
pub type Scored = (
    crate::eval::accuracy::Accuracy,
    f64,
    crate::blend::BlendSums,
);

/// Every bundle's blend under one light of one sky, against the truth's shadow ratio.
pub struct Blend<'a> {
    /// The sky's name.
    pub sky: &'a str,
    /// `sky`, `cells` or `sun`.
    pub light: &'a str,
    /// Each bundle's blend, in the bundles' order.
    pub scored: &'a [Scored],
    /// The cells' radiance.
    pub radiance: &'a [glam::Vec3],
    /// The truth's shadow ratio.
    pub t_ratio: &'a [f32],
    /// Bounces of the truth.
    pub truth_bounces: u32,
}

impl Blend<'_> {
    /// One row per bundle into `rows`; returns the composites of the first bundle of each bounce
    /// count, for the ring's crop.
    pub fn rows<'b>(
        &self,
        bundles: &'b [Baked],
        twins: &[(u32, u32, crate::bundle::Bundle)],
        rows: &mut Vec<BounceRow>,
    ) -> Vec<(u32, &'b crate::bundle::Bundle, crate::blend::BlendSums)> {
        // One set of floor pixels for every bundle of a blend: where the truth's ratio or any
        // bundle's is off 1 by over 1 %.
        let maps: Vec<Vec<f32>> = bundles
            .iter()
            .zip(self.scored)
            .map(|((_, _, _, (_, bundle)), s)| ratio_map(bundle, &s.2))
            .collect();
        let mask: Vec<bool> = (0..self.t_ratio.len())
            .map(|i| {
                (self.t_ratio[i] - 1.0).abs() > SHADOW_LEVEL
                    || maps.iter().any(|m| (m[i] - 1.0).abs() > SHADOW_LEVEL)
            })
            .collect();
        let mut composites = Vec::new();
        for (((b, samples, basis, (_, bundle)), (acc, blend_ms, sums)), map) in
            bundles.iter().zip(self.scored).zip(&maps)
        {
            let (rel, max, n) = ratio_error(map, self.t_ratio, &mask);
            // The bake's noise under the cells' light (not with the disks: the same bundles).
            let noise = twins
                .iter()
                .filter(|_| self.light != "sun" && *basis == 0.0)
                .find(|(tb, ts, _)| tb == b && ts == samples)
                .map(|(_, _, t)| bake_noise(bundle, t, self.radiance));
            rows.push(BounceRow {
                sky: self.sky.to_string(),
                dome: match bundle.nested() {
                    Some(nd) => format!("{}x{}²", nd.coarse().len(), nd.split()),
                    None => bundle.dome().len().to_string(),
                },
                light: self.light.to_string(),
                bounces: *b,
                bounce_samples: *samples,
                bounce_basis: *basis,
                bounce_frames: bundle.bounce_sources().map_or(0, |r| r.len()),
                truth_bounces: self.truth_bounces,
                rel_rmse_object: acc.rel_rmse_object,
                rel_rmse_shadow: rel,
                max_shadow_error: max,
                shadow_pixels: n,
                max_ratio: f64::from(map.iter().copied().fold(0.0, f32::max)),
                bake_seconds: bundle.header().bake_seconds,
                bundle_bytes: bundle.bytes(),
                blend_ms: *blend_ms,
                bake_noise_object: noise.map(|n| n.0),
                bake_noise_shadow: noise.map(|n| n.1),
            });
            if self.light == "sky" && composites.iter().all(|c: &(u32, _, _)| c.0 != *b) {
                composites.push((*b, bundle, sums.clone()));
            }
        }
        composites
    }
}

/// Light `sun`: the sky's disks as sources of their own (`[run] sun`), each disk's direct light
/// traced and, over a bounce bundle, its bounced light from the cells under it
/// ([`crate::sun::SunBounce`]); the cells take the sky without the disks. Each bundle's blend,
/// as [`score`] gives it, scored against `truth` (the sky itself).
pub fn sun_blends(
    sky: &dyn Environment,
    p: &crate::config::Pipeline,
    bundles: &[(
        u32,
        u32,
        f32,
        (crate::config::Pipeline, crate::bundle::Bundle),
    )],
    truth: &crate::eval::truth::TruthImages,
    repeats: usize,
) -> Vec<(
    crate::eval::accuracy::Accuracy,
    f64,
    crate::blend::BlendSums,
)> {
    use crate::sun::SunFrames;
    let disks = sky.disks();
    let r = cell_radiance(
        &crate::env::WithoutDisks(sky),
        crate::light::sampling_dome(&bundles[0].3.1),
    );
    bundles
        .iter()
        .map(|(_, _, _, (_, bundle))| {
            let frames: Vec<SunFrames> = disks
                .iter()
                .map(|d| SunFrames::render(&p.camera, &p.scene, bundle, d, 16))
                .collect();
            let (_, blend_ms, mut sums) = score(bundle, &r, truth, repeats);
            let sources: Vec<(&SunFrames, glam::Vec3)> = frames
                .iter()
                .zip(&disks)
                .map(|(f, d)| (f, d.radiance.as_vec3()))
                .collect();
            SunFrames::add_all(&sources, &mut sums);
            let acc = crate::eval::accuracy::accuracy(bundle, &sums, truth);
            (acc, blend_ms, sums)
        })
        .collect()
}
