//! Homographies of the board's plane: the least-squares fit of one to point pairs (DLT), and
//! the pose a board-to-normalized homography starts from (Zhang 2000). Below both the lattice
//! (which grows and checks one) and the pose (which starts from one).
//!
//! The board is the plane `z = 0`, so its homography to normalized image coordinates is
//! `H ∝ [r₁ r₂ t]`: `λ = 2/(|h₁| + |h₂|)`, `r₁ = λh₁`, `r₂ = λh₂`, `t = λh₃` (the sign that puts
//! the board in front), `R` the nearest rotation to `[r₁ r₂ r₁×r₂]` (polar decomposition by SVD).

use glam::{DMat3, DVec2, DVec3};

/// `h` applied to the point `p` (homogeneous, divided through).
pub fn apply(h: &DMat3, p: DVec2) -> DVec2 {
    let v = *h * DVec3::new(p.x, p.y, 1.0);
    DVec2::new(v.x / v.z, v.y / v.z)
}

/// The homography `H` with `H·(a, 1) ∝ (b, 1)` for pairs `(a, b)`, least squares (DLT, both sides
/// Hartley-normalized). `None` if degenerate.
pub fn fit_homography(pairs: &[(DVec2, DVec2)]) -> Option<DMat3> {
    if pairs.len() < 4 {
        return None;
    }
    let norm = |pts: &mut dyn Iterator<Item = DVec2>| -> DMat3 {
        let pts: Vec<DVec2> = pts.collect();
        let c = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
        let d = pts.iter().map(|p| (*p - c).length()).sum::<f64>() / pts.len() as f64;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        DMat3::from_cols(
            DVec3::new(s, 0.0, 0.0),
            DVec3::new(0.0, s, 0.0),
            DVec3::new(-s * c.x, -s * c.y, 1.0),
        )
    };
    let ta = norm(&mut pairs.iter().map(|p| p.0));
    let tb = norm(&mut pairs.iter().map(|p| p.1));
    let mut a = nalgebra::DMatrix::<f64>::zeros(2 * pairs.len(), 9);
    for (k, (p, q)) in pairs.iter().enumerate() {
        let (p, q) = (apply(&ta, *p), apply(&tb, *q));
        let r = [p.x, p.y, 1.0];
        for j in 0..3 {
            a[(2 * k, j)] = r[j];
            a[(2 * k, 6 + j)] = -q.x * r[j];
            a[(2 * k + 1, 3 + j)] = r[j];
            a[(2 * k + 1, 6 + j)] = -q.y * r[j];
        }
    }
    let svd = (a.transpose() * &a).symmetric_eigen();
    let (k, _) = svd
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = svd.eigenvectors.column(k);
    let hn = DMat3::from_cols(
        DVec3::new(h[0], h[3], h[6]),
        DVec3::new(h[1], h[4], h[7]),
        DVec3::new(h[2], h[5], h[8]),
    );
    let full = tb.inverse() * hn * ta;
    (full.is_finite() && full.determinant().abs() > 1e-300).then_some(full)
}

/// The rotation nearest `m` (polar decomposition by SVD, the determinant's sign forced to +1).
pub fn nearest_rotation(m: DMat3) -> DMat3 {
    let a = nalgebra::Matrix3::from_column_slice(&m.to_cols_array());
    let svd = a.svd(true, true);
    let (u, vt) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u = u;
        u.column_mut(2).neg_mut();
        r = u * vt;
    }
    DMat3::from_cols_slice(r.as_slice())
}

/// Zhang's start from a board-to-normalized homography `h`: `(R, t)` with the board in front of
/// the camera (`R` the nearest rotation to `[r₁ r₂ r₁×r₂]`).
pub fn start_from_homography(h: &DMat3) -> (DMat3, DVec3) {
    let (h1, h2, h3) = (h.x_axis, h.y_axis, h.z_axis);
    let mut lambda = 2.0 / (h1.length() + h2.length());
    if (h3 * lambda).z < 0.0 {
        lambda = -lambda;
    }
    let (r1, r2) = (h1 * lambda, h2 * lambda);
    (
        nearest_rotation(DMat3::from_cols(r1, r2, r1.cross(r2))),
        h3 * lambda,
    )
}
