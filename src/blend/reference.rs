//! The reference blend: one pixel, one cell at a time, in f64. Slow and obviously right.

use crate::bundle::{Bundle, PlaneSet};
use glam::{DVec3, Vec3};

/// The blended frames over the bundle's region, linear RGB, in the bundle's storage order.
#[derive(Debug, Clone, PartialEq)]
pub struct Blended {
    /// `I_o` on object pixels.
    pub object: Vec<[f32; 3]>,
    /// `I_o` on influence pixels (the real scene with the object's shadows).
    pub influence_with: Vec<[f32; 3]>,
    /// `I_s` on influence pixels (the real scene alone).
    pub influence_without: Vec<[f32; 3]>,
}

/// `Σ_i r_i · plane_i(pixel)` for every pixel of `set`, storage order.
/// With RGB transport (`bundle.channels() == 3`) channel `c` of source `i` is plane `3i + c`,
/// weighted by `r_i`'s channel `c` only.
pub fn weighted_sum(bundle: &Bundle, set: PlaneSet, weights: &[Vec3]) -> Vec<DVec3> {
    let layout = bundle.set_layout(set);
    let ch = bundle.channels();
    let mut out = vec![DVec3::ZERO; layout.len()];
    for (t, tile) in layout.tiles.iter().enumerate() {
        for (j, k) in tile.clone().enumerate() {
            for (i, r) in weights.iter().enumerate() {
                if ch == 1 {
                    out[k] += r.as_dvec3() * f64::from(bundle.plane(set, t, i).get(j));
                } else {
                    for c in 0..3 {
                        out[k][c] +=
                            f64::from(r[c]) * f64::from(bundle.plane(set, t, 3 * i + c).get(j));
                    }
                }
            }
        }
    }
    out
}

/// `I_o = ρ Σ r_i T°_i` on object pixels; on influence pixels `I_s = ρ Σ r_i Tˢ_i` and
/// `I_o = I_s − ρ Σ r_i D_i`.
///
/// # Panics
/// If `weights.len()` differs from the bundle's cell count.
pub fn blend(bundle: &Bundle, weights: &[Vec3]) -> Blended {
    assert_eq!(weights.len(), bundle.sources(), "one weight per source");
    let rgb = |v: DVec3, albedo: [f32; 3]| (v * Vec3::from(albedo).as_dvec3()).as_vec3().to_array();
    let object = weighted_sum(bundle, PlaneSet::Object, weights)
        .into_iter()
        .enumerate()
        .map(|(k, v)| rgb(v, bundle.albedo(false, k)))
        .collect();
    let s = weighted_sum(bundle, PlaneSet::Unshadowed, weights);
    let d = weighted_sum(bundle, PlaneSet::Shadow, weights);
    let influence_without = s
        .iter()
        .enumerate()
        .map(|(k, v)| rgb(*v, bundle.albedo(true, k)))
        .collect();
    let influence_with = s
        .iter()
        .zip(&d)
        .enumerate()
        .map(|(k, (s, d))| rgb((*s - *d).max(DVec3::ZERO), bundle.albedo(true, k)))
        .collect();
    Blended {
        object,
        influence_with,
        influence_without,
    }
}
