//! Anderson acceleration of a fixed-point iteration `x ← G(x)` (type II; Walker & Ni, "Anderson
//! acceleration for fixed-point iterations", SIAM J. Numer. Anal. 49, 2011).
//!
//! With the residuals `f_i = G(x_i) − x_i` of the last `depth + 1` iterates and their differences
//! `ΔF = [f_{i+1} − f_i]`, `ΔG = [G(x_{i+1}) − G(x_i)]`, the next iterate is
//!
//! ```text
//! x_{k+1} = G(x_k) − ΔG γ,   γ = argmin_γ ‖f_k − ΔF γ‖²
//! ```
//!
//! — the combination of the last steps whose linearized residual is smallest. On a linear
//! iteration `G(x) = Mx + b` it is GMRES on `(I − M) x = b` over the last steps, so a mode that
//! the plain iteration shrinks by `μ` a step (`μ` near 1: the alternation of light and albedo
//! beside an occluder, [`super::albedo`]) is removed in a few steps instead of `1/(1 − μ)`.
//! `γ` is solved by the normal equations with a ridge of `10⁻¹⁰` of their largest diagonal (the
//! columns are nearly dependent once the iteration has converged).

use nalgebra::{DMatrix, DVector};

/// The history of an accelerated iteration.
pub(super) struct Anderson {
    depth: usize,
    xs: Vec<Vec<f64>>,
    gs: Vec<Vec<f64>>,
}

impl Anderson {
    /// An accelerator that combines up to `depth` previous steps.
    pub(super) fn new(depth: usize) -> Self {
        Self {
            depth,
            xs: Vec::new(),
            gs: Vec::new(),
        }
    }

    /// The accelerated iterate after the plain step `x → g = G(x)`, or `None` (take `g`): on the
    /// first step, when the combination cannot be solved, or when it would make a value
    /// non-positive (an albedo; the history is then dropped, and the iteration starts over
    /// from `g`).
    pub(super) fn step(&mut self, x: &[f64], g: &[f64]) -> Option<Vec<f64>> {
        self.xs.push(x.to_vec());
        self.gs.push(g.to_vec());
        if self.xs.len() > self.depth + 1 {
            self.xs.remove(0);
            self.gs.remove(0);
        }
        let k = self.xs.len();
        if k < 2 {
            return None;
        }
        let (n, p) = (x.len(), k - 1);
        let f = |i: usize, r: usize| self.gs[i][r] - self.xs[i][r];
        let df = DMatrix::from_fn(n, p, |r, c| f(c + 1, r) - f(c, r));
        let fk = DVector::from_fn(n, |r, _| f(k - 1, r));
        let gram = df.transpose() * &df;
        let ridge = 1e-10 * gram.diagonal().max().max(1e-300);
        let gram = gram + DMatrix::identity(p, p) * ridge;
        let gamma = gram.cholesky()?.solve(&(df.transpose() * fk));
        let mut y = g.to_vec();
        for c in 0..p {
            for (r, v) in y.iter_mut().enumerate() {
                *v -= gamma[c] * (self.gs[c + 1][r] - self.gs[c][r]);
            }
        }
        if y.iter().any(|v| !v.is_finite() || *v <= 0.0) {
            self.xs.clear();
            self.gs.clear();
            return None;
        }
        Some(y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One step of a fixed-point iteration.
    type Step = Box<dyn Fn(&[f64]) -> Vec<f64>>;

    /// `G(x) = M x + b` on 40 unknowns, `M` diagonal in a rotated basis with one slow mode
    /// (0.99 a step), three middling (0.6–0.8) and fast ones (0.05), fixed point `x* = 1 + i/40`;
    /// the start `x* + Q·1`, every mode off by one.
    fn iteration() -> (Step, Vec<f64>, Vec<f64>) {
        let n = 40;
        let star: Vec<f64> = (0..n).map(|i| 1.0 + i as f64 / n as f64).collect();
        let mu: Vec<f64> = (0..n)
            .map(|i| match i {
                0 => 0.99,
                1..=3 => 0.5 + 0.1 * i as f64,
                _ => 0.05,
            })
            .collect();
        // An orthogonal basis: a Householder reflection of the axes.
        let v: Vec<f64> = (0..n).map(|i| ((i * 7 + 3) % 11) as f64 - 5.0).collect();
        let vv: f64 = v.iter().map(|a| a * a).sum();
        let q = move |r: usize, c: usize| f64::from(u8::from(r == c)) - 2.0 * v[r] * v[c] / vv;
        let m = DMatrix::from_fn(n, n, |r, c| (0..n).map(|k| q(r, k) * mu[k] * q(c, k)).sum());
        let start: Vec<f64> = (0..n)
            .map(|r| star[r] + (0..n).map(|k| q(r, k)).sum::<f64>())
            .collect();
        let s = DVector::from_vec(star.clone());
        let b = &s - &m * &s;
        let g: Step = Box::new(move |x: &[f64]| -> Vec<f64> {
            (&m * DVector::from_column_slice(x) + &b)
                .iter()
                .copied()
                .collect()
        });
        (g, star, start)
    }

    fn error(x: &[f64], star: &[f64]) -> f64 {
        x.iter()
            .zip(star)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn a_slow_mode_is_removed_in_a_few_steps_where_the_plain_iteration_crawls() {
        let (g, star, start) = iteration();
        let e0 = error(&start, &star);
        let (mut plain, mut fast) = (start.clone(), start);
        let mut acc = Anderson::new(4);
        for _ in 0..12 {
            plain = g(&plain);
            let gx = g(&fast);
            fast = acc.step(&fast, &gx).unwrap_or(gx);
            assert!(acc.xs.len() <= 5, "a history of depth + 1 iterates");
        }
        let (ep, ea) = (error(&plain, &star) / e0, error(&fast, &star) / e0);
        // The plain iteration keeps 0.99¹² ≈ 0.89 of the slow mode's share of the start (1/√40):
        // 0.14. Anderson over four steps: measured 4.9e-11; 1e-6 is the bound, which
        // the plain iteration misses by five orders.
        eprintln!("after 12 steps: plain {ep:.3e}, Anderson {ea:.3e} of the start's error");
        assert!(ep > 0.1, "plain iteration {ep}");
        assert!(ea < 1e-6, "Anderson {ea} (plain {ep})");
    }

    #[test]
    fn a_step_that_would_make_a_value_non_positive_is_not_taken() {
        let mut acc = Anderson::new(4);
        // `G(x) = x/2 − 0.1`, whose fixed point is −0.2: the extrapolation goes there.
        assert!(acc.step(&[1.0], &[0.4]).is_none());
        assert_eq!(acc.step(&[0.4], &[0.1]), None);
        assert!(acc.xs.is_empty(), "the history is dropped");
    }
}
