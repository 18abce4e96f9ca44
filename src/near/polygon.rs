//! The exact projected solid angle of a polygon: Lambert's contour formula.
//!
//! For a polygon with corners `x_i` wholly in the hemisphere `n·(x − p) ≥ 0` of a point `p`,
//! with `v_i = (x_i − p)/|x_i − p|`,
//!
//! ```text
//! ∫_P max(0, n·ω) dω = ½ |Σ_i θ_i (n · m_i)|,   θ_i = ∠(v_i, v_{i+1}),   m_i = (v_i × v_{i+1})/|v_i × v_{i+1}|
//! ```
//!
//! (Stokes' theorem on the cosine-weighted sphere; e.g. Arvo, "Analytic methods for simulated
//! light transport", 1995, eq. 3.2.) A polygon that crosses the point's tangent plane is first
//! clipped to the hemisphere ([`clip_to_hemisphere`]); a polygon behind it gives 0. The irradiance
//! from a uniform Lambertian polygon of radiance `L` is `L` times this.

use glam::DVec3;

/// The part of polygon `corners` on the side `n·(x − p) ≥ 0` (Sutherland–Hodgman against one
/// plane): empty when none of it is.
pub fn clip_to_hemisphere(p: DVec3, n: DVec3, corners: &[DVec3]) -> Vec<DVec3> {
    let k = corners.len();
    let mut out = Vec::with_capacity(k + 1);
    for i in 0..k {
        let (a, b) = (corners[i], corners[(i + 1) % k]);
        let (da, db) = (n.dot(a - p), n.dot(b - p));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// `∫_P max(0, n·ω) dω` of polygon `corners` (planar, convex or not, any winding) seen from `p`
/// with unit normal `n`, exactly (see the [module docs](self)).
pub fn projected_solid_angle(p: DVec3, n: DVec3, corners: &[DVec3]) -> f64 {
    let clipped = clip_to_hemisphere(p, n, corners);
    let k = clipped.len();
    if k < 3 {
        return 0.0;
    }
    let v: Vec<DVec3> = clipped
        .iter()
        .map(|&x| (x - p).normalize_or_zero())
        .collect();
    let mut sum = 0.0;
    for i in 0..k {
        let (a, b) = (v[i], v[(i + 1) % k]);
        let cross = a.cross(b);
        let s = cross.length();
        if s <= 0.0 {
            continue;
        }
        // The angle from atan2 (accurate for the short edges of a far or small patch, where
        // acos of a dot product near 1 loses half its digits).
        let theta = s.atan2(a.dot(b));
        sum += theta * n.dot(cross / s);
    }
    0.5 * sum.abs()
}
