//! The reference blend: one pixel, one cell at a time, in f64. Slow and obviously right.

use crate::bundle::Bundle;
use glam::{DVec3, Vec3};

/// The blended frames over the bundle's region, linear RGB.
#[derive(Debug, Clone, PartialEq)]
pub struct Blended {
    /// `I_o` for each O-set pixel (albedo applied).
    pub with_object: Vec<[f32; 3]>,
    /// `I_s` for each S-set pixel (albedo applied).
    pub without_object: Vec<[f32; 3]>,
}

/// `I_o(p) = ρ(p) Σ_i r_i T°_i(p)` over the O set and `I_s(p) = ρ(p) Σ_i r_i Tˢ_i(p)` over the S set.
///
/// # Panics
/// If `weights.len()` differs from the bundle's cell count.
pub fn blend(bundle: &Bundle, weights: &[Vec3]) -> Blended {
    let cells = bundle.dome().len();
    assert_eq!(weights.len(), cells, "one weight per cell");
    let o_len = bundle.o_pixels().len();
    let s_len = bundle.s_pixels().len();
    let objects = bundle.object_pixels();
    let mut with_object = Vec::with_capacity(o_len);
    for k in 0..o_len {
        let (t, j) = locate(bundle, k);
        let mut sum = DVec3::ZERO;
        for (i, r) in weights.iter().enumerate() {
            sum += r.as_dvec3() * f64::from(bundle.o_plane(t, i).get(j));
        }
        with_object.push(
            (sum * Vec3::from(bundle.albedo(k)).as_dvec3())
                .as_vec3()
                .to_array(),
        );
    }
    let mut without_object = Vec::with_capacity(s_len);
    for k in 0..s_len {
        let (t, j) = locate(bundle, k);
        let mut sum = DVec3::ZERO;
        for (i, r) in weights.iter().enumerate() {
            sum += r.as_dvec3() * f64::from(bundle.s_plane(t, i).get(j));
        }
        let albedo = Vec3::from(bundle.albedo(objects + k)).as_dvec3();
        without_object.push((sum * albedo).as_vec3().to_array());
    }
    Blended {
        with_object,
        without_object,
    }
}

/// Tile and index within the tile of set pixel `k`.
fn locate(bundle: &Bundle, k: usize) -> (usize, usize) {
    let size = bundle.header().tile_pixels as usize;
    (k / size, k % size)
}
