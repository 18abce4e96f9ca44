//! Real spherical harmonics, orthonormal on the unit sphere.
//!
//! `Y_l0 = P̃_l^0(cos θ)`, `Y_l,m = √2 P̃_l^m(cos θ) cos(mφ)` and `Y_l,−m = √2 P̃_l^m(cos θ)
//! sin(mφ)` for `m > 0`, with `P̃_l^m = N_lm P_l^m` the associated Legendre functions (no
//! Condon–Shortley phase) scaled by `N_lm = √((2l+1)/(4π) · (l−m)!/(l+m)!)`. `P̃` comes from
//! the stable three-term recurrences, never from factorials:
//!
//! ```text
//! P̃_0^0 = 1/√(4π),   P̃_m^m = √((2m+1)/(2m)) · sin θ · P̃_{m−1}^{m−1},
//! P̃_{m+1}^m = √(2m+3) · x · P̃_m^m,
//! P̃_l^m = a_lm (x P̃_{l−1}^m − b_lm P̃_{l−2}^m),  a_lm = √((4l²−1)/(l²−m²)),
//!                                               b_lm = √(((l−1)²−m²)/(4(l−1)²−1)).
//! ```
//!
//! Harmonics of band `B` are those with `l < B`: `B²` of them, index `l² + l + m`.

use glam::DVec3;

/// Harmonics with `l < bands`: `bands²`.
pub fn harmonic_count(bands: u32) -> usize {
    (bands as usize).pow(2)
}

/// Index of `(l, m)`, `|m| ≤ l`: `l² + l + m`.
pub fn sh_index(l: u32, m: i32) -> usize {
    (l as i64 * l as i64 + l as i64 + m as i64) as usize
}

/// Every real harmonic with `l < bands` at unit direction `d` (`θ` from +z, `φ` from +x towards
/// +y), into `out` (resized to `bands²`, ordered by [`sh_index`]).
pub fn real_sh(bands: u32, d: DVec3, out: &mut Vec<f64>) {
    let n = harmonic_count(bands);
    out.clear();
    out.resize(n, 0.0);
    if bands == 0 {
        return;
    }
    let x = d.z.clamp(-1.0, 1.0);
    let s = (d.x * d.x + d.y * d.y).sqrt();
    let phi = d.y.atan2(d.x);
    let lmax = bands as usize - 1;
    // P̃_l^m column by column in m; `pmm` is P̃_m^m.
    let mut pmm = 1.0 / (4.0 * std::f64::consts::PI).sqrt();
    for m in 0..=lmax {
        if m > 0 {
            pmm *= ((2 * m + 1) as f64 / (2 * m) as f64).sqrt() * s;
        }
        let (cos_m, sin_m) = ((m as f64 * phi).cos(), (m as f64 * phi).sin());
        let mut put = |l: usize, p: f64| {
            let (l, mi) = (l as u32, m as i32);
            if m == 0 {
                out[sh_index(l, 0)] = p;
            } else {
                out[sh_index(l, mi)] = std::f64::consts::SQRT_2 * p * cos_m;
                out[sh_index(l, -mi)] = std::f64::consts::SQRT_2 * p * sin_m;
            }
        };
        put(m, pmm);
        if m == lmax {
            break;
        }
        let mut p_prev = pmm;
        let mut p = ((2 * m + 3) as f64).sqrt() * x * pmm;
        put(m + 1, p);
        for l in m + 2..=lmax {
            let (lf, mf) = (l as f64, m as f64);
            let a = ((4.0 * lf * lf - 1.0) / (lf * lf - mf * mf)).sqrt();
            let b = (((lf - 1.0).powi(2) - mf * mf) / (4.0 * (lf - 1.0).powi(2) - 1.0)).sqrt();
            let next = a * (x * p - b * p_prev);
            p_prev = p;
            p = next;
            put(l, p);
        }
    }
}
