//! The radiance map (paper §2.1): a room's patches with the radiance the probe sees on them.
//!
//! The probe stands at a known point `P` of the scene. A probe pixel `p` records the mean
//! radiance over its footprint; the rays from `P` through [`SUBPIXELS`]² points of the footprint
//! meet the first patch on their way, so the pixel sees the fraction `f_pi` of its footprint on
//! patch `i`, and with uniform patches
//!
//! ```text
//! v_p = Σ_i f_pi L_i        ⇒   L = argmin Σ_p (v_p − f_p·L)² = (FᵀF)⁻¹ Fᵀ v
//! ```
//!
//! (clamped at 0): a pixel along a lamp's edge, half lamp and half ceiling, is unmixed instead of
//! brightening the ceiling and dimming the lamp. `F` is the same for every probe frame, so it and
//! the factor of `FᵀF` are made once ([`RadianceMap::new`]) and each frame costs a pass over the
//! covered pixels and an `n × n` back-substitution ([`RadianceMap::radiance`]). A pixel all of
//! whose footprint meets no patch sees light beyond the map (a window, an open sky): it stays on
//! the dome ([`RadianceMap::beyond`]); one partly beyond the map is left out of both (its share
//! of either is not known). A patch seen by less than half a pixel's footprint (behind another,
//! under the probe's horizon) is said so ([`RadianceMap::unseen`]), left out of the solve, and
//! takes the area-weighted mean radiance of the seen patches that share a corner with it, else of
//! every seen patch.

use super::Patch;
use crate::calib::ProbeCalib;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

/// Corners closer than this (metres) are the same corner of the mesh (neighbours for the fill).
const SHARED_CORNER: f64 = 1e-6;

/// Rays per side of a probe pixel's footprint when the map is made: the fractions `f_pi` to
/// 1/16 of a pixel.
pub const SUBPIXELS: u32 = 4;

/// A patch seen by less of the probe's footprints than this (in pixels) is unseen.
const MIN_SEEN: f64 = 0.5;

/// The patches of a room and the probe pixels that see each.
#[derive(Debug, Clone)]
pub struct RadianceMap {
    patches: Vec<Patch>,
    position: DVec3,
    size: (u32, u32),
    /// `F`'s entries over the seen patches, pixel by pixel: `(pixel, unknown, f_pi)`, the unknown
    /// the patch's index among [`Self::solved`] (one flat array: a frame's pass reads it in order).
    entries: Vec<(u32, u32, f32)>,
    /// Per patch, `Σ_p f_pi`: how many pixels' worth of the probe sees it.
    coverage: Vec<f64>,
    /// Per probe pixel, whether it sees past every patch (or is outside the lens).
    beyond: Vec<bool>,
    /// Per patch, the patches sharing a corner with it.
    neighbours: Vec<Vec<u32>>,
    /// The seen patches (the solve's unknowns) and the Cholesky factor of their `FᵀF`.
    solved: Vec<u32>,
    factor: Option<nalgebra::Cholesky<f64, nalgebra::Dyn>>,
    /// Probe radiometry: linear probe values → camera units.
    scale: [f32; 3],
}

/// The first of `patches` that the ray `origin + t·dir`, `t > 0`, meets, and its `t`
/// (Möller–Trumbore, both faces).
pub fn first_patch(patches: &[Patch], origin: DVec3, dir: DVec3) -> Option<(usize, f64)> {
    // A ray along the edge two triangles share meets one of them (not neither, by rounding).
    const EDGE: f64 = 1e-9;
    let mut best: Option<(usize, f64)> = None;
    for (i, p) in patches.iter().enumerate() {
        let [a, b, c] = p.corners;
        let (e1, e2) = (b - a, c - a);
        let h = dir.cross(e2);
        let det = e1.dot(h);
        if det.abs() < 1e-14 {
            continue;
        }
        let s = origin - a;
        let u = s.dot(h) / det;
        if !(-EDGE..=1.0 + EDGE).contains(&u) {
            continue;
        }
        let q = s.cross(e1);
        let v = dir.dot(q) / det;
        if v < -EDGE || u + v > 1.0 + EDGE {
            continue;
        }
        let t = e2.dot(q) / det;
        if t > 1e-9 && best.is_none_or(|(_, bt)| t < bt) {
            best = Some((i, t));
        }
    }
    best
}

impl RadianceMap {
    /// The map of `patches` (their radiance unused) as the probe calibrated by `probe` sees them
    /// from `position` (scene frame, metres): each pixel centre's ray.
    pub fn new(patches: Vec<Patch>, probe: &ProbeCalib, position: DVec3) -> Self {
        let lens = &probe.lens;
        let (w, h) = (lens.width, lens.height);
        let k = SUBPIXELS;
        let share = 1.0 / f64::from(k * k);
        // Per pixel: its fractions on patches, and whether any of its footprint is beyond them.
        let seen: Vec<(Vec<(u32, f64)>, bool)> = (0..w * h)
            .into_par_iter()
            .map(|px| {
                let mut on: Vec<(u32, f64)> = Vec::new();
                let mut past = false;
                for a in 0..k {
                    for b in 0..k {
                        let at = DVec2::new(
                            f64::from(px % w) + (f64::from(b) + 0.5) / f64::from(k),
                            f64::from(px / w) + (f64::from(a) + 0.5) / f64::from(k),
                        );
                        let hit = lens.unproject(at).and_then(|d| {
                            first_patch(&patches, position, (probe.to_scene * d).normalize())
                        });
                        match hit {
                            Some((i, _)) => match on.iter_mut().find(|e| e.0 == i as u32) {
                                Some(e) => e.1 += share,
                                None => on.push((i as u32, share)),
                            },
                            None => past = true,
                        }
                    }
                }
                (on, past)
            })
            .collect();
        let mut coverage = vec![0.0; patches.len()];
        let mut rows = Vec::new();
        let mut beyond = vec![false; seen.len()];
        for (px, (on, past)) in seen.into_iter().enumerate() {
            if on.is_empty() {
                beyond[px] = true;
            } else if !past {
                for &(i, f) in &on {
                    coverage[i as usize] += f;
                }
                rows.push((px as u32, on));
            }
        }
        let neighbours = (0..patches.len())
            .map(|i| {
                (0..patches.len())
                    .filter(|&j| {
                        j != i
                            && patches[i].corners.iter().any(|a| {
                                patches[j]
                                    .corners
                                    .iter()
                                    .any(|b| a.distance(*b) < SHARED_CORNER)
                            })
                    })
                    .map(|j| j as u32)
                    .collect()
            })
            .collect();
        let solved: Vec<u32> = (0..patches.len() as u32)
            .filter(|&i| coverage[i as usize] >= MIN_SEEN)
            .collect();
        let mut column = vec![usize::MAX; patches.len()];
        for (c, &i) in solved.iter().enumerate() {
            column[i as usize] = c;
        }
        let mut gram = nalgebra::DMatrix::<f64>::zeros(solved.len(), solved.len());
        for (_, on) in &rows {
            for &(i, fi) in on {
                for &(j, fj) in on {
                    let (ci, cj) = (column[i as usize], column[j as usize]);
                    if ci != usize::MAX && cj != usize::MAX {
                        gram[(ci, cj)] += fi * fj;
                    }
                }
            }
        }
        // A ridge of 10⁻⁹ of each diagonal: two patches the probe sees only together (the same
        // fractions in every pixel) split their light evenly instead of failing the factor.
        for c in 0..solved.len() {
            gram[(c, c)] += 1e-9 * gram[(c, c)].max(f64::MIN_POSITIVE);
        }
        let entries = rows
            .iter()
            .flat_map(|(px, on)| {
                on.iter()
                    .filter(|&&(i, _)| column[i as usize] != usize::MAX)
                    .map(|&(i, f)| (*px, column[i as usize] as u32, f as f32))
                    .collect::<Vec<_>>()
            })
            .collect();
        Self {
            patches,
            position,
            size: (w, h),
            entries,
            coverage,
            beyond,
            neighbours,
            solved,
            factor: gram.cholesky(),
            scale: probe.radiometry.scale,
        }
    }

    /// The patches (geometry; radiance as given).
    pub fn patches(&self) -> &[Patch] {
        &self.patches
    }

    /// Where the probe stands.
    pub fn position(&self) -> DVec3 {
        self.position
    }

    /// How many probe pixels' worth of footprint see patch `i` (`Σ_p f_pi`).
    pub fn coverage(&self, i: usize) -> f64 {
        self.coverage[i]
    }

    /// Patches the probe does not see (less than half a pixel's footprint).
    pub fn unseen(&self) -> usize {
        self.patches.len() - self.solved.len()
    }

    /// Each patch's radiance in camera units from `linear`, a linear probe frame (RGB
    /// interleaved, the calibration's size): the pixels' footprints unmixed (`(FᵀF)⁻¹ Fᵀ v`, the
    /// [module docs](self)) times the probe's
    /// radiometric scale; a patch no pixel sees as the [module docs](self) say.
    ///
    /// # Panics
    /// If `linear` is not of the probe's size.
    pub fn radiance(&self, linear: &[f32]) -> Vec<DVec3> {
        let (w, h) = self.size;
        assert_eq!(
            linear.len(),
            (w * h * 3) as usize,
            "a frame of the probe's size"
        );
        let s = DVec3::new(
            f64::from(self.scale[0]),
            f64::from(self.scale[1]),
            f64::from(self.scale[2]),
        );
        let n = self.patches.len();
        let mut seen: Vec<Option<DVec3>> = vec![None; n];
        if let Some(factor) = &self.factor {
            // Fᵀv per channel, then (FᵀF)⁻¹ of it.
            let mut rhs = nalgebra::DMatrix::<f64>::zeros(self.solved.len(), 3);
            for &(px, c, f) in &self.entries {
                let k = 3 * px as usize;
                let f = f64::from(f);
                for ch in 0..3 {
                    rhs[(c as usize, ch)] += f * f64::from(linear[k + ch]);
                }
            }
            let l = factor.solve(&rhs);
            for (c, &i) in self.solved.iter().enumerate() {
                let v = DVec3::new(l[(c, 0)], l[(c, 1)], l[(c, 2)]).max(DVec3::ZERO);
                seen[i as usize] = Some(v * s);
            }
        }
        let mean_of = |ids: &mut dyn Iterator<Item = usize>| {
            let (mut sum, mut area) = (DVec3::ZERO, 0.0);
            for j in ids {
                if let Some(l) = seen[j] {
                    let a = self.patches[j].area();
                    sum += l * a;
                    area += a;
                }
            }
            (area > 0.0).then(|| sum / area)
        };
        (0..n)
            .map(|i| {
                seen[i]
                    .or_else(|| mean_of(&mut self.neighbours[i].iter().map(|&j| j as usize)))
                    .or_else(|| mean_of(&mut (0..n)))
                    .unwrap_or(DVec3::ZERO)
            })
            .collect()
    }

    /// `linear` with every pixel that sees a patch (any of its footprint) set to zero: the light
    /// beyond the map, for the dome's cells (their radiance is then the window's share of each
    /// cell).
    ///
    /// # Panics
    /// If `linear` is not of the probe's size.
    pub fn beyond(&self, linear: &[f32]) -> Vec<f32> {
        let mut out = Vec::new();
        self.beyond_into(linear, &mut out);
        out
    }

    /// [`RadianceMap::beyond`] into `out` (its buffer reused from update to update).
    ///
    /// # Panics
    /// If `linear` is not of the probe's size.
    pub fn beyond_into(&self, linear: &[f32], out: &mut Vec<f32>) {
        assert_eq!(
            linear.len(),
            self.beyond.len() * 3,
            "a frame of the probe's size"
        );
        out.clear();
        out.extend(
            linear
                .chunks_exact(3)
                .zip(&self.beyond)
                .flat_map(|(v, &b)| if b { [v[0], v[1], v[2]] } else { [0.0; 3] }),
        );
    }
}
