//! Non-negative least squares, Lawson–Hanson, in the Gram form:
//!
//! ```text
//! minimize ½ xᵀ G x − gᵀ x   subject to x ≥ 0,     G = AᵀA + λ² RᵀR (symmetric positive definite), g = Aᵀb
//! ```
//!
//! which is `min ‖Ax − b‖² + λ²‖Rx‖²` over `x ≥ 0` without ever holding `A` (the light from shadows
//! keeps `G` for thousands of pixels as one `n × n` matrix). The active-set method of Lawson and
//! Hanson (1974, ch. 23): the passive set `P` grows by the variable of largest negative gradient
//! `w = g − Gx`; each step solves the unconstrained problem on `P` (Cholesky of `G_PP`) and, if that
//! leaves the feasible set, steps back to its boundary and drops the variables that hit zero. It
//! ends at the KKT point: `x ≥ 0`, `w_i ≤ tol` where `x_i = 0`, `|w_i| ≤ tol` where `x_i > 0` —
//! exact, not an iterative approximation.
//!
//! The factor of `G_PP` grows by one row per variable that joins `P` (`O(p²)`); when variables
//! leave, only the rows from the first one that left are redone.
//!
//! A warm start from a previous solution (the light of the last frame) begins with its support as
//! `P`: when the light changed little, one or two Cholesky solves finish.
//!
//! The `nnls` crate implements the same algorithm but takes `A` itself, has no warm start and
//! brings `ndarray`; the linear algebra here is `nalgebra`'s.

use nalgebra::{DMatrix, DVector};

/// The solution and how it was reached.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// `x ≥ 0`.
    pub x: Vec<f64>,
    /// Cholesky solves made.
    pub solves: usize,
    /// Whether the KKT conditions hold within the tolerance (false only if the iteration limit
    /// stopped it).
    pub converged: bool,
}

/// Solve `min ½xᵀGx − gᵀx, x ≥ 0`, from `warm` (a feasible point whose support starts the passive
/// set) or from 0.
///
/// # Panics
/// If the sizes disagree.
pub fn solve(gram: &DMatrix<f64>, g: &DVector<f64>, warm: Option<&[f64]>) -> Solution {
    let n = g.len();
    assert_eq!(gram.shape(), (n, n), "G is n × n");
    let scale = gram.diagonal().iter().fold(0.0f64, |m, v| m.max(v.abs()))
        * g.iter().fold(0.0f64, |m, v| m.max(v.abs()))
        / gram
            .diagonal()
            .iter()
            .fold(f64::MIN_POSITIVE, |m, v| m.max(v.abs()));
    // Gradient tolerance: relative to the problem's scale (g's and G x's magnitude).
    let tol = 1e-10 * scale.max(f64::MIN_POSITIVE);
    let mut x = vec![0.0; n];
    let mut passive = vec![false; n];
    if let Some(w) = warm {
        assert_eq!(w.len(), n, "warm start of n values");
        for i in 0..n {
            if w[i] > 0.0 && w[i].is_finite() {
                x[i] = w[i];
                passive[i] = true;
            }
        }
    }
    let mut solves = 0;
    let max_outer = 3 * n + 10;
    let mut first = warm.is_some() && passive.iter().any(|p| *p);
    let mut factor = Factor::new(n);
    if !factor.rebuild(gram, &passive) {
        return Solution {
            x: vec![0.0; n],
            solves,
            converged: false,
        };
    }
    for _ in 0..max_outer {
        if !first {
            // The most negative gradient outside P (w = g − Gx).
            let mut best = None;
            for i in 0..n {
                if passive[i] {
                    continue;
                }
                let wi = g[i] - (0..n).map(|j| gram[(i, j)] * x[j]).sum::<f64>();
                if wi > tol && best.is_none_or(|(_, b)| wi > b) {
                    best = Some((i, wi));
                }
            }
            let Some((t, _)) = best else {
                return Solution {
                    x,
                    solves,
                    converged: true,
                };
            };
            passive[t] = true;
            if !factor.push(gram, t) {
                // G_PP not positive definite (cannot happen for SPD G): stop where we are.
                return Solution {
                    x,
                    solves,
                    converged: false,
                };
            }
        }
        first = false;
        // Inner loop: the unconstrained solution on P, stepped back into the feasible set.
        loop {
            let z = factor.solve(g);
            solves += 1;
            // The largest step toward z that keeps x ≥ 0, and the variable that sets it.
            let mut step: Option<(f64, usize)> = None;
            for i in 0..n {
                if passive[i] && z[i] <= 0.0 {
                    let a = x[i] / (x[i] - z[i]);
                    if step.is_none_or(|(b, _)| a < b) {
                        step = Some((a, i));
                    }
                }
            }
            let Some((alpha, stop)) = step else {
                x = z;
                break;
            };
            for i in 0..n {
                if passive[i] {
                    x[i] += alpha * (z[i] - x[i]);
                }
            }
            // The variable that set the step is at zero exactly; others that reached it leave too.
            x[stop] = 0.0;
            for i in 0..n {
                if passive[i] && x[i] <= 0.0 {
                    passive[i] = false;
                    x[i] = 0.0;
                }
            }
            if !factor.retain(gram, &passive) {
                return Solution {
                    x,
                    solves,
                    converged: false,
                };
            }
        }
    }
    Solution {
        x,
        solves,
        converged: false,
    }
}

/// The Cholesky factor `L Lᵀ = G_PP` of the passive set, in the order its variables joined: a new
/// variable adds one row (a forward substitution, `O(p²)`, where factoring afresh is `O(p³)`); when
/// variables leave, the rows from the first one that left are redone. Solves are two triangular
/// substitutions.
struct Factor {
    n: usize,
    order: Vec<usize>,
    /// Row-major, `n` wide; rows and columns `< order.len()` are in use.
    l: Vec<f64>,
}

impl Factor {
    fn new(n: usize) -> Self {
        Self {
            n,
            order: Vec::with_capacity(n),
            l: vec![0.0; n * n],
        }
    }

    /// Factor the passive set afresh (ascending order); false if `G_PP` is not positive definite.
    fn rebuild(&mut self, gram: &DMatrix<f64>, passive: &[bool]) -> bool {
        self.order.clear();
        (0..passive.len())
            .filter(|&i| passive[i])
            .all(|i| self.push(gram, i))
    }

    /// Drop the variables no longer in `passive`. The rows before the first one dropped are the
    /// factor of their own leading block and stay; the rest are pushed again (`O((p − i)·p²)` for a
    /// first drop at position `i`: cheap when, as usual, a recent arrival leaves).
    fn retain(&mut self, gram: &DMatrix<f64>, passive: &[bool]) -> bool {
        let Some(first) = self.order.iter().position(|&v| !passive[v]) else {
            return true;
        };
        let again: Vec<usize> = self.order[first + 1..]
            .iter()
            .copied()
            .filter(|&v| passive[v])
            .collect();
        self.order.truncate(first);
        again.into_iter().all(|v| self.push(gram, v))
    }

    /// Add variable `t`: the new row `y` solves `L y = G[P, t]`, its diagonal is
    /// `√(G_tt − y·y)`. False if that is not positive (to rounding).
    fn push(&mut self, gram: &DMatrix<f64>, t: usize) -> bool {
        let (n, p) = (self.n, self.order.len());
        for i in 0..p {
            let dot: f64 = (0..i).map(|k| self.l[i * n + k] * self.l[p * n + k]).sum();
            self.l[p * n + i] = (gram[(self.order[i], t)] - dot) / self.l[i * n + i];
        }
        let d = gram[(t, t)] - (0..p).map(|k| self.l[p * n + k].powi(2)).sum::<f64>();
        // Not positive (or NaN): G_PP is not positive definite to rounding.
        if d.is_nan() || d <= 1e-14 * gram[(t, t)].abs() {
            return false;
        }
        self.l[p * n + p] = d.sqrt();
        self.order.push(t);
        true
    }

    /// `z` with `z_P = G_PP⁻¹ g_P`, zero elsewhere.
    fn solve(&self, g: &DVector<f64>) -> Vec<f64> {
        let (n, p) = (self.n, self.order.len());
        let mut y = vec![0.0; p];
        for i in 0..p {
            let row = &self.l[i * n..i * n + i];
            let v = g[self.order[i]] - row.iter().zip(&y[..i]).map(|(a, b)| a * b).sum::<f64>();
            y[i] = v / self.l[i * n + i];
        }
        for i in (0..p).rev() {
            let v = y[i] - (i + 1..p).map(|k| self.l[k * n + i] * y[k]).sum::<f64>();
            y[i] = v / self.l[i * n + i];
        }
        let mut z = vec![0.0; n];
        for (i, &o) in self.order.iter().enumerate() {
            z[o] = y[i];
        }
        z
    }
}

/// `z` with `z_P = G_PP⁻¹ g_P` and zero elsewhere; `None` if `G_PP` is not positive definite.
/// (The plain factorization from scratch: the tests' reference for [`Factor`].)
#[cfg_attr(not(test), allow(dead_code))]
fn solve_on(gram: &DMatrix<f64>, g: &DVector<f64>, passive: &[bool]) -> Option<Vec<f64>> {
    let idx: Vec<usize> = (0..passive.len()).filter(|&i| passive[i]).collect();
    let p = idx.len();
    let mut z = vec![0.0; passive.len()];
    if p == 0 {
        return Some(z);
    }
    let sub = DMatrix::from_fn(p, p, |r, c| gram[(idx[r], idx[c])]);
    let rhs = DVector::from_fn(p, |r, _| g[idx[r]]);
    let sol = sub.cholesky()?.solve(&rhs);
    for (k, &i) in idx.iter().enumerate() {
        z[i] = sol[k];
    }
    Some(z)
}

/// The KKT residual of `x`: the largest violation of `x ≥ 0`, `w ≤ 0` at `x = 0`, `w = 0` at `x > 0`,
/// with `w = g − Gx`. What the tests hold every solution to.
pub fn kkt_violation(gram: &DMatrix<f64>, g: &DVector<f64>, x: &[f64]) -> f64 {
    let xv = DVector::from_column_slice(x);
    let w = g - gram * &xv;
    (0..x.len())
        .map(|i| {
            if x[i] < 0.0 {
                -x[i]
            } else if x[i] == 0.0 {
                w[i].max(0.0)
            } else {
                w[i].abs()
            }
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{hash4, unit_pair};

    /// A random least-squares problem `A` (m × n), `b`, in Gram form.
    fn problem(m: usize, n: usize, seed: u64) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>) {
        let a = DMatrix::from_fn(m, n, |r, c| {
            unit_pair(hash4(seed, r as u64, c as u64, 1)).0 - 0.5
        });
        let b = DVector::from_fn(m, |r, _| {
            unit_pair(hash4(seed, r as u64, 0, 2)).0 * 2.0 - 1.0
        });
        let gram = a.transpose() * &a;
        let g = a.transpose() * b;
        (gram, g, a)
    }

    fn objective(gram: &DMatrix<f64>, g: &DVector<f64>, x: &[f64]) -> f64 {
        let x = DVector::from_column_slice(x);
        0.5 * (x.transpose() * gram * &x)[0] - g.dot(&x)
    }

    /// The exact answer by brute force: the best of the unconstrained solutions on every support
    /// that is feasible.
    fn brute(gram: &DMatrix<f64>, g: &DVector<f64>) -> Vec<f64> {
        let n = g.len();
        let mut best = (0.0, vec![0.0; n]);
        for mask in 1u32..(1 << n) {
            let passive: Vec<bool> = (0..n).map(|i| mask & (1 << i) != 0).collect();
            if let Some(z) = solve_on(gram, g, &passive)
                && z.iter().all(|v| *v >= 0.0)
            {
                let f = objective(gram, g, &z);
                if f < best.0 {
                    best = (f, z);
                }
            }
        }
        best.1
    }

    #[test]
    fn equals_brute_force_on_small_problems() {
        for seed in 0..200 {
            let n = 1 + (seed as usize % 6);
            let (gram, g, _) = problem(12, n, seed);
            let s = solve(&gram, &g, None);
            let want = brute(&gram, &g);
            assert!(s.converged);
            for (a, b) in s.x.iter().zip(&want) {
                // Both are exact solutions of the same 6 × 6 system: 1e-9 covers the rounding of
                // two different factorization orders.
                assert!(
                    (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
                    "seed {seed}: {:?} vs {want:?}",
                    s.x
                );
            }
        }
    }

    #[test]
    fn kkt_holds_and_warm_starts_agree() {
        for seed in 0..20 {
            let (gram, g, _) = problem(300, 60, seed);
            let cold = solve(&gram, &g, None);
            assert!(cold.converged);
            // Tolerance of the stopping rule is 1e-10 of the scale; 1e-8 of |g| allows rounding.
            let scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(kkt_violation(&gram, &g, &cold.x) <= 1e-8 * scale);
            // A neighbouring problem (the light of the next frame), warm-started from this one's
            // solution: scaled, and nudged by 2 % of the gradient's scale.
            let (gram2, g2, _) = problem(300, 60, seed);
            let nudge = DVector::from_fn(60, |r, _| {
                (unit_pair(hash4(seed, r as u64, 9, 4)).0 - 0.5) * 0.04 * scale
            });
            let g2 = g2 * 1.05 + nudge;
            let warm = solve(&gram2, &g2, Some(&cold.x));
            let fresh = solve(&gram2, &g2, None);
            assert!(warm.converged && fresh.converged);
            for (a, b) in warm.x.iter().zip(&fresh.x) {
                assert!((a - b).abs() <= 1e-8 * (1.0 + b.abs()));
            }
            assert!(
                warm.solves < fresh.solves,
                "{} vs {}",
                warm.solves,
                fresh.solves
            );
        }
    }

    /// The grown factor solves as the factorization from scratch does, after pushes and rebuilds.
    #[test]
    fn the_grown_factor_equals_a_fresh_factorization() {
        let (gram, g, _) = problem(120, 40, 7);
        let mut f = Factor::new(40);
        let mut passive = vec![false; 40];
        for (k, t) in [5usize, 17, 2, 33, 8, 21, 39, 0].into_iter().enumerate() {
            passive[t] = true;
            assert!(f.push(&gram, t));
            if k == 4 {
                passive[17] = false;
                assert!(f.rebuild(&gram, &passive));
            }
            if k == 6 {
                // Two leave, one early in the order: the rows from it on are redone.
                passive[2] = false;
                passive[21] = false;
                assert!(f.retain(&gram, &passive));
            }
            let want = solve_on(&gram, &g, &passive).unwrap();
            for (a, b) in f.solve(&g).iter().zip(&want) {
                // Two factorizations of the same ≤ 8 × 8 system: rounding only.
                assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{k}");
            }
        }
    }

    #[test]
    fn a_zero_right_side_gives_zero() {
        let (gram, _, _) = problem(30, 8, 3);
        let s = solve(&gram, &DVector::zeros(8), None);
        assert_eq!(s.x, vec![0.0; 8]);
    }
}
