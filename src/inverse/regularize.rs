//! The regularizer of the light from shadows and the rule that sets its strength.
//!
//! The penalty is `‖R L‖² = Σ_{i~j} (L_i − L_j)² + ε² Σ_i L_i²`: differences between neighbouring
//! cells of the dome (its graph Laplacian `Δ`) plus a small ridge `ε² = RIDGE · mean deg(i)` that
//! makes `RᵀR = Δ + ε²I` positive definite. In standard form (`y = R L`, `Ã = T R⁻¹`) the problem is
//! ordinary Tikhonov, whose generalized cross-validation function is cheap from the eigenvalues
//! `s_k²` and vectors `V` of `ÃᵀÃ = R⁻ᵀ TᵀT R⁻¹`, computed once per observation:
//!
//! ```text
//! GCV(λ) = m · RSS(λ) / (m − Σ_k f_k)²,   f_k = s_k² / (s_k² + λ²),
//! RSS(λ) = Σ_k (1 − f_k)² β_k² + (‖b‖² − Σ_k β_k²),   β = Vᵀ Ãᵀ b / s
//! ```
//!
//! (Golub, Heath and Wahba 1979). `λ` is the minimizer over a log grid; it is chosen on the
//! unconstrained problem and then used with the constraint `L ≥ 0`. `Σ f_k` is the effective
//! number of parameters the shadows determine — the report's conditioning figure, beside `s_k`.

use crate::dome::Dome;
use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// `ε²` of the ridge relative to the Laplacian's mean diagonal.
pub const RIDGE: f64 = 1e-3;

/// Log-spaced `λ` candidates per decade, and decades below the largest singular value.
const GRID_PER_DECADE: usize = 4;
const GRID_DECADES: usize = 7;

/// The penalty and the spectrum of the standard-form system.
#[derive(Debug, Clone)]
pub struct Regularizer {
    /// `RᵀR`.
    pub penalty: DMatrix<f64>,
    /// Lower Cholesky factor `C` of `RᵀR = C Cᵀ` (`R = Cᵀ`).
    factor: DMatrix<f64>,
    /// Eigenvectors of `ÃᵀÃ`, one per column.
    vectors: DMatrix<f64>,
    /// Its eigenvalues `s_k²`, clamped at 0.
    pub singular_squared: Vec<f64>,
    /// Rows of the observation.
    rows: usize,
}

/// The penalty matrix `Δ + ε²I` of `dome`.
pub fn penalty(dome: &Dome) -> DMatrix<f64> {
    let n = dome.len();
    let mut p = DMatrix::zeros(n, n);
    for (i, c) in dome.cells().iter().enumerate() {
        for &j in &c.neighbours {
            let j = j as usize;
            if j != i {
                // Each pair once from each side: symmetric whatever the neighbour lists say.
                p[(i, j)] -= 0.5;
                p[(j, i)] -= 0.5;
                p[(i, i)] += 0.5;
                p[(j, j)] += 0.5;
            }
        }
    }
    let mean_degree = (0..n).map(|i| p[(i, i)]).sum::<f64>() / n.max(1) as f64;
    let ridge = RIDGE * mean_degree.max(1.0);
    for i in 0..n {
        p[(i, i)] += ridge;
    }
    p
}

impl Regularizer {
    /// The regularizer for transport Gram matrix `TᵀT` of `rows` pixels on `dome`.
    ///
    /// # Panics
    /// If `gram` is not `n × n` for the dome's `n` cells.
    pub fn new(gram: &DMatrix<f64>, rows: usize, dome: &Dome) -> Self {
        Self::with_penalty(gram, rows, penalty(dome))
    }

    /// The same with the penalty matrix `RᵀR` given.
    ///
    /// # Panics
    /// If the sizes disagree or `penalty` is not positive definite.
    pub fn with_penalty(gram: &DMatrix<f64>, rows: usize, penalty: DMatrix<f64>) -> Self {
        assert_eq!(gram.shape(), penalty.shape(), "TᵀT of the dome's cells");
        let factor = penalty
            .clone()
            .cholesky()
            .expect("Δ + ε²I is positive definite")
            .l();
        // ÃᵀÃ = C⁻¹ (TᵀT) C⁻ᵀ.
        let left = factor
            .solve_lower_triangular(gram)
            .expect("C is non-singular");
        let m = factor
            .solve_lower_triangular(&left.transpose())
            .expect("C is non-singular");
        let m = (&m + m.transpose()) * 0.5;
        let eig = SymmetricEigen::new(m);
        Self {
            penalty,
            factor,
            vectors: eig.eigenvectors,
            singular_squared: eig.eigenvalues.iter().map(|v| v.max(0.0)).collect(),
            rows,
        }
    }

    /// Singular values of `Ã`, largest first.
    pub fn singular_values(&self) -> Vec<f64> {
        let mut s: Vec<f64> = self.singular_squared.iter().map(|v| v.sqrt()).collect();
        s.sort_by(|a, b| b.total_cmp(a));
        s
    }

    /// The 2-norm condition number of the regularized system in standard form at `lambda`, the
    /// stacked `[Ã; λI]`: `√((s_max² + λ²) / (s_min² + λ²))`, how much the solve can amplify the
    /// pixels' noise into the light. At `λ = 0` it is `Ã`'s own, infinite when the shadows leave a
    /// direction of the light undetermined.
    pub fn condition(&self, lambda: f64) -> f64 {
        let l2 = lambda * lambda;
        let (lo, hi) = self
            .singular_squared
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), s| {
                (lo.min(*s), hi.max(*s))
            });
        if self.singular_squared.is_empty() {
            return 1.0;
        }
        ((hi + l2) / (lo + l2)).sqrt()
    }

    /// The effective number of parameters at `lambda`: `Σ s_k²/(s_k² + λ²)`.
    pub fn effective_parameters(&self, lambda: f64) -> f64 {
        let l2 = lambda * lambda;
        self.singular_squared.iter().map(|s| s / (s + l2)).sum()
    }

    /// The GCV minimizer for right side `b`, given `Tᵀb` and `‖b‖²`: `(λ, GCV(λ))`.
    pub fn gcv(&self, tb: &DVector<f64>, b_norm2: f64) -> (f64, f64) {
        let c = self
            .factor
            .solve_lower_triangular(tb)
            .expect("C is non-singular");
        let vc = self.vectors.transpose() * c;
        // β_k² = (V_kᵀ c)² / s_k² where s_k > 0.
        let smax = self.singular_squared.iter().fold(0.0f64, |a, b| a.max(*b));
        let floor = smax * 1e-14;
        let beta2: Vec<f64> = self
            .singular_squared
            .iter()
            .zip(vc.iter())
            .map(|(s, v)| if *s > floor { v * v / s } else { 0.0 })
            .collect();
        let outside = (b_norm2 - beta2.iter().sum::<f64>()).max(0.0);
        let m = self.rows as f64;
        let top = smax.sqrt();
        let mut best = (top, f64::INFINITY);
        for k in 0..=GRID_PER_DECADE * GRID_DECADES {
            let lambda = top * 10f64.powf(-(k as f64) / GRID_PER_DECADE as f64);
            let l2 = lambda * lambda;
            let (mut rss, mut dof) = (outside, 0.0);
            for (s, b2) in self.singular_squared.iter().zip(&beta2) {
                let f = s / (s + l2);
                rss += (1.0 - f).powi(2) * b2;
                dof += f;
            }
            let denom = (m - dof).max(1e-9);
            let score = m * rss / (denom * denom);
            if score < best.1 {
                best = (lambda, score);
            }
        }
        best
    }
}
