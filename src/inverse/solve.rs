//! Solving one camera frame for the light: the regularized NNLS of [`super`], warm-started from the
//! last frame, with the per-solve figures the report carries.

use super::nnls;
use super::observe::Observation;
use super::regularize::Regularizer;
use crate::color::luminance;
use crate::dome::Dome;
use glam::Vec3;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// A channel needs at least one usable pixel in this many of the observed ones (a sunlit floor
/// that clips leaves the shadows: a few percent of the pixels).
pub const MIN_USABLE_FRACTION: usize = 50;

/// How the light is solved; `[run] light = { kind = "shadows", … }` and `relight still`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ShadowSettings {
    /// Pixels solved from (shadowed ones first, see [`super::observe`]).
    pub max_pixels: usize,
    /// Regularization strength; absent: chosen by GCV on the first frame that sees every pixel,
    /// then kept.
    pub lambda: Option<f64>,
    /// Linear camera values at or above this are saturated and left out.
    pub saturation: f32,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        Self {
            max_pixels: 3000,
            lambda: None,
            saturation: 0.98,
        }
    }
}

/// One solve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShadowEstimate {
    /// Radiance per cell in camera units: the blend weights.
    #[serde(skip)]
    pub radiance: Vec<Vec3>,
    /// Radiance of each extra source solved beside the cells (a sun's disk), camera units.
    #[serde(skip)]
    pub extra_radiance: Vec<Vec3>,
    /// The suns (and lamps) found in the shadows and solved beside the cells
    /// ([`ShadowLight::estimate_with_suns`]): direction, angular radius and radiance in camera
    /// units; empty without a search or when the shadows show none.
    #[serde(skip)]
    pub suns: Vec<crate::env::Sun>,
    /// Directions and sizes tried by this frame's search for suns (0: none searched, the last
    /// ones kept).
    pub sun_evaluations: usize,
    /// Whether this frame determined the light; false: too few usable pixels (a black, saturated
    /// or broken frame, no shadow in view) and `radiance` is the last good estimate (zero before
    /// the first).
    pub observable: bool,
    /// The regularization strength used.
    pub lambda: f64,
    /// Effective number of parameters the shadows determine at `lambda` (`Σ f_k`).
    pub effective_parameters: f64,
    /// The condition number of the regularized system at `lambda`
    /// ([`crate::inverse::regularize::Regularizer::condition`]); 0 when the frame did not determine the light.
    pub condition: f64,
    /// Relative RMS residual `‖T L − I/ρ‖ / ‖I/ρ‖` (luminance-weighted mean of the channels).
    pub residual: f64,
    /// Pixels used (of the observation's), green channel.
    pub pixels: usize,
    /// Pixels each channel (red, green, blue) could use: unclipped, finite, non-negative.
    pub usable: [usize; 3],
    /// Cholesky solves of the three channels together.
    pub solves: usize,
    /// Whether every channel's NNLS reached its KKT point.
    pub converged: bool,
    /// Wall time of the solve, ms.
    pub solve_ms: f64,
}

/// A camera frame's right-hand sides ([`ShadowLight::frame`]).
#[derive(Debug, Clone)]
pub(super) struct Frame {
    /// `I/ρ` per channel, zero where not usable.
    pub b: [DVector<f64>; 3],
    /// Which rows each channel can use.
    pub valid: [Vec<bool>; 3],
    /// Per channel, `TᵀT` over its usable rows when some are not (made on first use: a search
    /// for suns solves a channel many times).
    grams: [std::sync::OnceLock<DMatrix<f64>>; 3],
    /// Per channel, `Tᵀb`.
    tb: [std::sync::OnceLock<DVector<f64>>; 3],
}

/// One channel's solve ([`ShadowLight::solve_channel`]).
#[derive(Debug, Clone)]
pub(super) struct ChannelSolve {
    /// The cells' radiances, then the extra sources'.
    pub x: Vec<f64>,
    /// `‖A x − b‖²`.
    pub rss: f64,
    /// The penalized objective at `x`: `rss` plus the penalty.
    pub objective: f64,
    /// `‖b‖²`.
    pub bb: f64,
    /// Cholesky solves.
    pub solves: usize,
    /// Whether the NNLS reached its KKT point.
    pub converged: bool,
}

/// One source solved beside the cells (a sun's disk): its transport at every observed pixel, per
/// channel — the same for all three with direct light only, and with bounces each channel's own
/// bounced light added.
#[derive(Debug, Clone)]
pub(super) struct SourceColumn(pub [DVector<f64>; 3]);

impl SourceColumn {
    /// Channel `c`'s column.
    pub fn channel(&self, c: usize) -> &DVector<f64> {
        &self.0[c]
    }
}

/// The suns a solver has found in the shadows and keeps between frames (the search is
/// `super::sun`'s).
#[derive(Debug, Clone, Default)]
pub(super) struct FoundSuns {
    /// The disks (radiance unused).
    pub disks: Vec<crate::env::Sun>,
    /// Their columns at `SunSearch::side`.
    pub columns: Vec<SourceColumn>,
    /// Whether a search was made.
    pub searched: bool,
    /// Updates since.
    pub since: u32,
    /// The relative residual right after it.
    pub residual: f64,
    /// Whether pixels were added along the disks' shadow edges.
    pub edges_added: bool,
    /// The disks' radiance in the last frame that determined the light (what a frame that does
    /// not keeps, with the cells' last light).
    pub radiance: Vec<glam::Vec3>,
}

/// The light-from-shadows solver of one observation.
#[derive(Debug, Clone)]
pub struct ShadowLight {
    obs: Observation,
    settings: ShadowSettings,
    /// `TᵀT` over every observed pixel: one for all channels, or with bounces one per channel.
    grams: Vec<DMatrix<f64>>,
    reg: Regularizer,
    lambda: Option<f64>,
    last: Option<[Vec<f64>; 3]>,
    last_radiance: Vec<Vec3>,
    /// The dome solved for (its cells' directions for the sun search, its transport for the
    /// pixels added along a sun's shadow edge).
    dome: Dome,
    /// The suns found in the shadows so far ([`ShadowLight::estimate_with_suns`]).
    pub(super) found: FoundSuns,
    /// Set: a search for suns under way stops at its next step (its result is then not wanted:
    /// the run that asked for it has ended).
    cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// A room's near sources solved beside the cells ([`ShadowLight::with_near`]).
    pub(super) near: Option<Vec<SourceColumn>>,
}

impl ShadowLight {
    /// A solver for `obs` on `dome` (the observation's cells).
    ///
    /// # Panics
    /// If the observation is not of this dome's cells.
    pub fn new(obs: Observation, dome: &Dome, settings: ShadowSettings) -> Self {
        assert_eq!(
            obs.transport.ncols(),
            dome.len(),
            "an observation of this dome"
        );
        let grams = grams_of(&obs);
        // Green's (index 1 of three, or the one for all): the channel the light's shape is solved in.
        let reg = Regularizer::new(&grams[grams.len() / 2], obs.pixels.len(), dome);
        Self {
            last_radiance: vec![Vec3::ZERO; dome.len()],
            obs,
            settings,
            grams,
            reg,
            lambda: settings.lambda,
            last: None,
            dome: dome.clone(),
            found: Default::default(),
            cancel: None,
            near: None,
        }
    }

    /// Channel `c`'s `TᵀT` over every observed pixel.
    fn gram(&self, c: usize) -> &DMatrix<f64> {
        self.grams.get(c).unwrap_or(&self.grams[0])
    }

    /// The observation solved from.
    pub fn observation(&self) -> &Observation {
        &self.obs
    }

    /// Stop a search for suns (in [`ShadowLight::estimate_with_suns`]) at its next step once
    /// `flag` is set; what it found by then is kept.
    pub fn cancel_when(&mut self, flag: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>) {
        self.cancel = flag;
    }

    /// Whether the flag of [`ShadowLight::cancel_when`] is set.
    pub(super) fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// The dome it solves for.
    pub(super) fn dome(&self) -> &Dome {
        &self.dome
    }

    /// The dome's cells it solves for.
    pub fn dome_cells(&self) -> &[crate::dome::Cell] {
        self.dome.cells()
    }

    /// Observe `pixels` too ([`Observation::extend_with`]: the scene model's albedo, the bake's
    /// sampling) and solve from them from now on; the regularizer's spectrum is computed again
    /// and the last light kept as the warm start. Returns how many were added.
    pub fn add_pixels(
        &mut self,
        camera: &crate::scene::Camera,
        scene: &crate::scene::Scene,
        pixels: &[u32],
    ) -> usize {
        let added = self.obs.extend_with(camera, scene, &self.dome, pixels);
        if added > 0 {
            self.grams = grams_of(&self.obs);
            self.reg = Regularizer::with_penalty(
                self.gram(1),
                self.obs.pixels.len(),
                self.reg.penalty.clone(),
            );
        }
        added
    }

    /// The settings it solves with.
    pub fn settings(&self) -> &ShadowSettings {
        &self.settings
    }

    /// Solve with albedo `albedo` (one per observed pixel) from now on: a textured surface's, as
    /// [`super::albedo::fit_albedo`] finds it.
    ///
    /// # Panics
    /// If there is not one albedo per observed pixel.
    pub fn set_albedo(&mut self, albedo: Vec<Vec3>) {
        assert_eq!(
            albedo.len(),
            self.obs.pixels.len(),
            "one albedo per observed pixel"
        );
        self.obs.albedo = albedo;
    }

    /// What the model predicts at each observed pixel under light `radiance`, before its albedo:
    /// `Σ_i T_ji L_i` per channel (with bounces, each channel's own transport).
    pub fn predict(&self, radiance: &[Vec3]) -> Vec<glam::DVec3> {
        let t = [0, 1, 2].map(|c| self.obs.transport_of(c));
        (0..t[0].nrows())
            .map(|j| {
                let mut s = glam::DVec3::ZERO;
                for (i, l) in radiance.iter().enumerate() {
                    let l = l.as_dvec3();
                    s += glam::DVec3::new(
                        l.x * t[0][(j, i)],
                        l.y * t[1][(j, i)],
                        l.z * t[2][(j, i)],
                    );
                }
                s
            })
            .collect()
    }

    /// What estimate `est` (of the last frame solved) predicts at each observed pixel, albedo
    /// included: `ρ_j (Σ_i T_ji L_i + Σ_k s_jk σ_k)` per channel, the suns' disks found in the
    /// shadows (`s_k`, their columns) among them: the frame the solve explains, for
    /// [`super::fit`].
    pub fn fitted(&self, est: &ShadowEstimate) -> Vec<glam::DVec3> {
        let mut v = self.predict(&est.radiance);
        let columns = &self.found.columns;
        if columns.len() == est.extra_radiance.len() {
            for (col, sigma) in columns.iter().zip(&est.extra_radiance) {
                let sigma = sigma.as_dvec3();
                for (j, p) in v.iter_mut().enumerate() {
                    *p += glam::DVec3::new(
                        col.channel(0)[j] * sigma.x,
                        col.channel(1)[j] * sigma.y,
                        col.channel(2)[j] * sigma.z,
                    );
                }
            }
        }
        for (p, a) in v.iter_mut().zip(&self.obs.albedo) {
            *p *= a.as_dvec3();
        }
        v
    }

    /// The regularizer (singular values, effective parameters).
    pub fn regularizer(&self) -> &Regularizer {
        &self.reg
    }

    /// Solve camera frame `linear` (linear RGB in camera units, `width × height` pixels, full scale
    /// 1) for the light.
    ///
    /// # Panics
    /// If `linear` is not of the observation's size.
    pub fn estimate(&mut self, linear: &[[f32; 3]]) -> ShadowEstimate {
        // A room's near sources, when it has them, are extra sources of every solve.
        let near = self.near.take();
        let est = self.estimate_with(linear, near.as_deref().unwrap_or(&[]));
        self.near = near;
        est
    }

    /// The usable right-hand sides of camera frame `linear`, per channel: `b = I/ρ` on the rows
    /// that are finite, non-negative and unsaturated (a warm lamp clips red before green: each
    /// channel keeps the rows it can use), zero elsewhere.
    ///
    /// # Panics
    /// If `linear` is not of the observation's size.
    pub(super) fn frame(&self, linear: &[[f32; 3]]) -> Frame {
        let obs = &self.obs;
        assert_eq!(
            linear.len(),
            (obs.width * obs.height) as usize,
            "a frame of the camera's size"
        );
        let m = obs.pixels.len();
        let mut valid = [vec![false; m], vec![false; m], vec![false; m]];
        let mut b = [DVector::zeros(m), DVector::zeros(m), DVector::zeros(m)];
        for (j, &p) in obs.pixels.iter().enumerate() {
            let v = linear[p as usize];
            for c in 0..3 {
                if v[c].is_finite() && v[c] >= 0.0 && v[c] < self.settings.saturation {
                    valid[c][j] = true;
                    b[c][j] = f64::from(v[c] / obs.albedo[j][c].max(1e-3));
                }
            }
        }
        Frame {
            b,
            valid,
            grams: Default::default(),
            tb: Default::default(),
        }
    }

    /// `λ`: the settings' or the one chosen before, else GCV's on green (the channel the light's
    /// shape is solved in) over its usable rows — when some were left out, on their own spectrum
    /// (once: `λ` is kept from then on).
    pub(super) fn lambda_for(&mut self, f: &Frame) -> f64 {
        if let Some(l) = self.lambda {
            return l;
        }
        let obs = &self.obs;
        let m = obs.pixels.len();
        let rows = &f.valid[1];
        let mut lum = f.b[1].clone();
        let masked_reg;
        let reg = if rows.iter().all(|r| *r) {
            &self.reg
        } else {
            for j in 0..m {
                if !rows[j] {
                    lum[j] = 0.0;
                }
            }
            let count = rows.iter().filter(|r| **r).count();
            masked_reg = Regularizer::with_penalty(
                &masked_gram(self.gram(1), obs.transport_of(1), rows),
                count,
                self.reg.penalty.clone(),
            );
            &masked_reg
        };
        let tl = obs.transport_of(1).tr_mul(&lum);
        let (l, _) = reg.gcv(&tl, lum.norm_squared());
        *self.lambda.insert(l)
    }

    /// GCV's `λ` for the cells when `extra` sources (unregularized columns, see
    /// [`ShadowLight::solve_channel`]) are solved beside them, on green's usable rows of `f`: the
    /// extra unknowns projected out (variable projection), `T' = (I − P_S) T`, `b' = (I − P_S) b`
    /// with `P_S` the projector on the columns, and GCV on `T'`'s spectrum with `m − k` rows. A
    /// sun's crisp shadow is then the sun's to explain, not high-frequency cells' (without the
    /// column GCV keeps nearly every cell free).
    pub(super) fn lambda_with(&self, f: &Frame, extra: &[SourceColumn]) -> f64 {
        let obs = &self.obs;
        let (m, k) = (obs.pixels.len(), extra.len());
        let valid = &f.valid[1];
        let t = obs.transport_of(1);
        let gram = if valid.iter().all(|v| *v) {
            self.gram(1)
        } else {
            f.grams[1].get_or_init(|| masked_gram(self.gram(1), t, valid))
        };
        let tb = f.tb[1].get_or_init(|| t.tr_mul(&f.b[1]));
        let rows = valid.iter().filter(|v| **v).count();
        let bb = f.b[1].norm_squared();
        let (g, tb, bb) = if k == 0 {
            (gram.clone(), tb.clone(), bb)
        } else {
            let s = DMatrix::from_fn(m, k, |j, q| {
                if valid[j] {
                    extra[q].channel(1)[j]
                } else {
                    0.0
                }
            });
            let cross = t.tr_mul(&s);
            let mut ss = s.tr_mul(&s);
            for q in 0..k {
                ss[(q, q)] += 1e-12 * ss[(q, q)].max(f64::MIN_POSITIVE);
            }
            let Some(ch) = ss.cholesky() else {
                return self.lambda.unwrap_or(0.0);
            };
            let sb = s.tr_mul(&f.b[1]);
            let w = ch.solve(&cross.transpose());
            let u = ch.solve(&sb);
            (
                gram - &cross * &w,
                tb - &cross * &u,
                (bb - sb.dot(&u)).max(0.0),
            )
        };
        let reg =
            Regularizer::with_penalty(&g, rows.saturating_sub(k).max(1), self.reg.penalty.clone());
        reg.gcv(&tb, bb).0
    }

    /// Keep `lambda` from now on (unless the settings fix one).
    pub(super) fn keep_lambda(&mut self, lambda: f64) {
        if self.settings.lambda.is_none() {
            self.lambda = Some(lambda);
        }
    }

    /// Channel `c` of `f` solved at `lambda` with the dome's cells and `extra` sources beside
    /// them (one column of transport per source, one value per observed pixel: a sun's disk),
    /// each one more non-negative unknown without the cells' smoothness penalty:
    ///
    /// ```text
    /// minimize ‖T L + S σ − b‖² + λ² ‖R L‖² + ε_S ‖σ‖²   over L ≥ 0, σ ≥ 0
    /// ```
    ///
    /// (`ε_S = 10⁻⁹ · SᵀS`'s diagonal: only to keep the system positive definite). `warm` starts
    /// the NNLS (a shorter one is padded with zeros).
    pub(super) fn solve_channel(
        &self,
        f: &Frame,
        c: usize,
        lambda: f64,
        extra: &[SourceColumn],
        warm: Option<&[f64]>,
    ) -> ChannelSolve {
        let obs = &self.obs;
        let t = obs.transport_of(c);
        let (m, n, k) = (obs.pixels.len(), t.ncols(), extra.len());
        let valid = &f.valid[c];
        let gram = if valid.iter().all(|v| *v) {
            self.gram(c)
        } else {
            f.grams[c].get_or_init(|| masked_gram(self.gram(c), t, valid))
        };
        let tb = f.tb[c].get_or_init(|| t.tr_mul(&f.b[c])).clone();
        let (data, g) = if k == 0 {
            (std::borrow::Cow::Borrowed(gram), tb)
        } else {
            let s = DMatrix::from_fn(m, k, |j, q| {
                if valid[j] {
                    extra[q].channel(c)[j]
                } else {
                    0.0
                }
            });
            let cross = t.tr_mul(&s);
            let ss = s.tr_mul(&s);
            let mut data = DMatrix::zeros(n + k, n + k);
            data.view_mut((0, 0), (n, n)).copy_from(gram);
            data.view_mut((0, n), (n, k)).copy_from(&cross);
            data.view_mut((n, 0), (k, n)).copy_from(&cross.transpose());
            data.view_mut((n, n), (k, k)).copy_from(&ss);
            let mut g = DVector::zeros(n + k);
            g.rows_mut(0, n).copy_from(&tb);
            g.rows_mut(n, k).copy_from(&s.tr_mul(&f.b[c]));
            (std::borrow::Cow::Owned(data), g)
        };
        let mut system = data.clone().into_owned();
        {
            let mut cells = system.view_mut((0, 0), (n, n));
            cells += &self.reg.penalty * (lambda * lambda);
        }
        for q in n..n + k {
            system[(q, q)] += 1e-9 * data[(q, q)].max(f64::MIN_POSITIVE);
        }
        let warm: Option<Vec<f64>> = match warm {
            Some(w) => Some(
                (0..n + k)
                    .map(|i| w.get(i).copied().unwrap_or(0.0))
                    .collect(),
            ),
            None => unconstrained_clipped(&system, &g),
        };
        let s = nnls::solve(&system, &g, warm.as_deref());
        // The residual from the Gram form: ‖Ax − b‖² = xᵀ(AᵀA)x − 2xᵀ(Aᵀb) + ‖b‖² over the rows
        // used (b is zero on the others); the objective adds the penalty.
        let x = DVector::from_column_slice(&s.x);
        let bb = f.b[c].norm_squared();
        let xgx = (x.transpose() * data.as_ref() * &x)[0];
        let xsx = (x.transpose() * &system * &x)[0];
        ChannelSolve {
            rss: (xgx - 2.0 * x.dot(&g) + bb).max(0.0),
            objective: (xsx - 2.0 * x.dot(&g) + bb).max(0.0),
            bb,
            solves: s.solves,
            converged: s.converged,
            x: s.x,
        }
    }

    /// [`ShadowLight::estimate`] with `extra` sources beside the dome's cells (see
    /// [`ShadowLight::solve_channel`]): the estimate's `radiance` is the cells', and
    /// `extra_radiance` one value per extra source.
    pub(super) fn estimate_with(
        &mut self,
        linear: &[[f32; 3]],
        extra: &[SourceColumn],
    ) -> ShadowEstimate {
        self.estimate_frame(linear, extra).0
    }

    /// [`ShadowLight::estimate_with`], and the frame it was solved from.
    pub(super) fn estimate_frame(
        &mut self,
        linear: &[[f32; 3]],
        extra: &[SourceColumn],
    ) -> (ShadowEstimate, Frame) {
        let t0 = Instant::now();
        let f = self.frame(linear);
        let m = self.obs.pixels.len();
        let n = self.obs.transport.ncols();
        let (usable, solvable, bright) = {
            let (valid, b) = (&f.valid, &f.b);
            let used = |c: usize| valid[c].iter().filter(|v| **v).count();
            let shadowed_used = |c: usize| {
                (0..m)
                    .filter(|&j| valid[c][j] && self.obs.shadowed[j])
                    .count()
            };
            // A channel is solved from its own pixels when at least 1 in MIN_USABLE_FRACTION of
            // them is usable, some of them shadowed; a channel clipped almost everywhere (blue
            // under a blue sky, red under a warm lamp, with the exposure set on green) takes
            // green's light times its ratio to green.
            let enough = |c: usize| used(c) * MIN_USABLE_FRACTION >= m && shadowed_used(c) > 0;
            let bright = b.iter().map(|v| v.norm_squared()).sum::<f64>() > 0.0;
            (
                [used(0), used(1), used(2)],
                std::array::from_fn::<bool, 3, _>(enough),
                bright,
            )
        };
        // Too little left in green (the channel the light's shape is solved in), or no light at
        // all: the last good light.
        if !solvable[1] || !bright {
            return (self.fallback(t0, usable), f);
        }
        let lambda = self.lambda_for(&f);
        let mut solves = 0;
        let mut converged = true;
        let mut xs: [Vec<f64>; 3] = Default::default();
        let (mut num, mut den) = (0.0, 0.0);
        // Green first (the brightest channel, warm from the last frame or the unconstrained
        // solution), then red and blue warm from green.
        for c in [1usize, 0, 2] {
            if !solvable[c] {
                let ratio = self.channel_ratio(c, &f.b, &f.valid);
                xs[c] = xs[1].iter().map(|v| v * ratio).collect();
                continue;
            }
            let warm = match (&self.last, c) {
                (Some(last), _) => Some(last[c].clone()),
                (None, 1) => None,
                (None, _) => Some(xs[1].clone()),
            };
            let s = self.solve_channel(&f, c, lambda, extra, warm.as_deref());
            solves += s.solves;
            converged &= s.converged;
            let w = [0.2126, 0.7152, 0.0722][c];
            num += w * s.rss;
            den += w * s.bb;
            xs[c] = s.x;
        }
        let radiance: Vec<Vec3> = (0..n)
            .map(|i| Vec3::new(xs[0][i] as f32, xs[1][i] as f32, xs[2][i] as f32))
            .collect();
        let extra_radiance: Vec<Vec3> = (n..n + extra.len())
            .map(|i| Vec3::new(xs[0][i] as f32, xs[1][i] as f32, xs[2][i] as f32))
            .collect();
        debug_assert!(radiance.iter().all(|v| v.is_finite()));
        self.last = Some(xs);
        self.last_radiance.clone_from(&radiance);
        let est = ShadowEstimate {
            radiance,
            extra_radiance,
            suns: Vec::new(),
            sun_evaluations: 0,
            observable: true,
            lambda,
            effective_parameters: self.reg.effective_parameters(lambda),
            condition: self.reg.condition(lambda),
            residual: (num / den.max(1e-300)).sqrt(),
            pixels: usable[1],
            usable,
            solves,
            converged,
            solve_ms: t0.elapsed().as_secs_f64() * 1e3,
        };
        (est, f)
    }

    /// Channel `c`'s light over green's: from the last estimate if there is one, else from the
    /// pixels where both are usable (`Σ b_c / Σ b_g`, albedo already divided out), else 1.
    fn channel_ratio(&self, c: usize, b: &[DVector<f64>; 3], valid: &[Vec<bool>; 3]) -> f64 {
        if let Some(last) = &self.last {
            let (sc, sg): (f64, f64) = (last[c].iter().sum(), last[1].iter().sum());
            if sg > 0.0 {
                return sc / sg;
            }
        }
        let (mut sc, mut sg) = (0.0, 0.0);
        for j in 0..b[1].len() {
            if valid[c][j] && valid[1][j] {
                sc += b[c][j];
                sg += b[1][j];
            }
        }
        if sg > 0.0 { sc / sg } else { 1.0 }
    }

    /// Forget the suns found so far: the next [`ShadowLight::estimate_with_suns`] searches
    /// afresh (another frame of a clip, its sun elsewhere), keeping `λ` and the warm start.
    pub fn forget_suns(&mut self) {
        let edges_added = self.found.edges_added;
        self.found = FoundSuns {
            edges_added,
            ..Default::default()
        };
    }

    /// Forget the last estimate and the chosen `λ` (a new scene or sky: the next frame chooses
    /// again and starts cold).
    pub fn reset(&mut self) {
        self.lambda = self.settings.lambda;
        self.last = None;
        self.last_radiance.fill(Vec3::ZERO);
        self.found = Default::default();
    }

    fn fallback(&self, t0: Instant, usable: [usize; 3]) -> ShadowEstimate {
        ShadowEstimate {
            radiance: self.last_radiance.clone(),
            extra_radiance: Vec::new(),
            suns: Vec::new(),
            sun_evaluations: 0,
            observable: false,
            lambda: self.lambda.unwrap_or(0.0),
            effective_parameters: 0.0,
            condition: 0.0,
            residual: 0.0,
            pixels: usable[1],
            usable,
            solves: 0,
            converged: true,
            solve_ms: t0.elapsed().as_secs_f64() * 1e3,
        }
    }
}

/// Per channel `TᵀT` of `obs`'s transport: one matrix for direct light (the same in every
/// channel), three with bounces.
fn grams_of(obs: &Observation) -> Vec<DMatrix<f64>> {
    let gram = |t: &DMatrix<f64>| t.transpose() * t;
    match &obs.bounced {
        Some(t) => t.iter().map(gram).collect(),
        None => vec![gram(&obs.transport)],
    }
}

/// `TᵀT` over the rows marked valid: the whole Gram matrix less the left-out rows' outer products
/// when they are few (`k·n²` instead of `m·n²`), recomputed from the kept rows otherwise.
fn masked_gram(gram: &DMatrix<f64>, t: &DMatrix<f64>, valid: &[bool]) -> DMatrix<f64> {
    let out: Vec<usize> = (0..valid.len()).filter(|&j| !valid[j]).collect();
    if 4 * out.len() < valid.len() {
        let mut g = gram.clone();
        for &j in &out {
            let row = t.row(j).transpose();
            g.ger(-1.0, &row, &row, 1.0);
        }
        g
    } else {
        let mut kept = t.clone();
        for &j in &out {
            kept.row_mut(j).fill(0.0);
        }
        kept.transpose() * &kept
    }
}

/// The unconstrained minimizer of `½xᵀGx − gᵀx` clipped at 0: a feasible warm start whose support
/// is usually close to the constrained one's.
fn unconstrained_clipped(system: &DMatrix<f64>, g: &DVector<f64>) -> Option<Vec<f64>> {
    let z = system.clone().cholesky()?.solve(g);
    Some(z.iter().map(|v| v.max(0.0)).collect())
}

/// The total luminance of the light, `Σ lum(L_i)`, for comparing estimates.
pub fn total_luminance(r: &[Vec3]) -> f64 {
    r.iter().map(|v| f64::from(luminance(*v))).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{hash4, unit_pair};

    /// The downdate and the recomputation are the same matrix (to rounding), on both sides of the
    /// switch between them.
    #[test]
    fn masked_gram_equals_the_gram_of_the_kept_rows() {
        let t = DMatrix::from_fn(200, 30, |r, c| unit_pair(hash4(5, r as u64, c as u64, 0)).0);
        let gram = t.transpose() * &t;
        for every in [3usize, 50] {
            let valid: Vec<bool> = (0..200).map(|j| j % every != 0).collect();
            let mut kept = t.clone();
            for (j, ok) in valid.iter().enumerate() {
                if !ok {
                    kept.row_mut(j).fill(0.0);
                }
            }
            let want = kept.transpose() * &kept;
            let got = masked_gram(&gram, &t, &valid);
            // Entries are sums of ~200 products of magnitude 1: 1e-10 is far above f64 rounding
            // and far below one row's contribution (~0.25).
            assert!((got - want).abs().max() < 1e-10, "every {every}");
        }
    }
}
