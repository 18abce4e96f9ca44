//! The sun (and a room's lamps) found in the real occluders' shadows: a compact source solved as
//! a disk of its own beside the dome's cells.
//!
//! A 0.53° sun in a 7° cell is that cell's uniform light to the dome: the shadows it casts have
//! the cell's penumbra, and the solve smears its light over the cell and its neighbours (soft
//! streaks along the occluder's shadow where the truth has one crisp shadow). Its shadow's sharp
//! edge fixes its direction far more finely than any cell. So, per search:
//!
//! 1. the frame is solved on the dome alone ([`super::ShadowLight::estimate`]); the cells with the
//!    most light (radiance × solid angle) are the starting directions;
//! 2. a disk at direction `ω` and angular radius `r` has the transport `s(ω, r)` at each observed
//!    pixel (`(1/π) ∫_D V cos`, [`crate::sun::unshadowed_at`]), one more column of the system with
//!    its radiance `σ ≥ 0` as one more unknown of the NNLS, unregularized:
//!
//!    ```text
//!    F(ω, r) = min over L ≥ 0, σ ≥ 0 of ‖T L + s(ω, r) σ − b‖² + λ² ‖R L‖²
//!    ```
//!
//!    `F` is smooth in `ω` at the scale of the shadow's edge moving by a pixel; it is minimized
//!    by a pattern search in the tangent plane of `ω` (four moves, the step halved when none
//!    improves, from half a cell down to [`SunSearch::min_step_deg`]), then over `ln r` where the
//!    penumbra resolves it (a flat `F` keeps the sun's 0.265°), then over `ω` again;
//! 3. the disk is kept when it lowers `F` by [`SunSearch::min_gain`] of the dome's and its
//!    radiance is [`SunSearch::min_contrast`] times the sky's around it (an overcast sky has no
//!    such source: the search keeps none); then the next source is searched for with the kept
//!    ones in the system (a room's second lamp), up to [`SunSearch::max_sources`];
//! 4. on the first search, the camera pixels along the kept disks' shadow edges (the penumbra of
//!    a 1° disk about each) join the observation ([`SunSearch::edge_pixels`]: the observation's
//!    grid is too coarse to place an edge) and each disk is refined again on them, with the
//!    others in the system, on [`SunSearch::side`]² directions;
//! 5. every channel is solved with the kept disks' columns.
//!
//! A live run searches on its first frame and every [`SunSearch::research_every`] updates after
//! (or when the residual with the kept disks grows by half): in between, the disks' directions
//! are kept and only the light is solved (one NNLS per channel, as without suns).

use super::ShadowEstimate;
use super::ShadowLight;
use super::solve::{Frame, SourceColumn};
use crate::env::{SUN_ANGULAR_RADIUS, Sun};
use crate::scene::{Camera, Scene, SurfaceKind};
use glam::DVec3;
use nalgebra::DVector;
use rayon::prelude::*;
use std::time::Instant;

/// How the suns are searched for in the shadows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SunSearch {
    /// Most sources found (`[run] sun`'s `max-sources`).
    pub max_sources: usize,
    /// Directions per side of a disk for the kept disks' columns (`[run] sun`'s `side`).
    pub side: u32,
    /// Directions per side while searching (cheaper).
    pub search_side: u32,
    /// The search stops refining the direction at this step, degrees.
    pub min_step_deg: f64,
    /// A disk is kept when it lowers the objective by this fraction of the one without it.
    pub min_gain: f64,
    /// … and its radiance is this many times the mean of the cells within
    /// [`SunSearch::NEIGHBOURHOOD_DEG`] of it.
    pub min_contrast: f64,
    /// Search again after this many updates (live).
    pub research_every: u32,
    /// Most pixels added along the found disks' shadow edges (the observation's grid is too
    /// coarse to place an edge: a 12 cm post's shadow tip is four grid pixels); 0: none.
    pub edge_pixels: usize,
}

impl SunSearch {
    /// The sky "around" a disk, for its contrast.
    pub const NEIGHBOURHOOD_DEG: f64 = 20.0;
    /// Largest angular radius searched, degrees (the probe's detector's limit: larger sources
    /// the cells resolve).
    pub const MAX_RADIUS_DEG: f64 = 4.0;
    /// Smallest angular radius searched, degrees.
    pub const MIN_RADIUS_DEG: f64 = 0.1;

    /// The search of `[run] sun`'s settings.
    pub fn new(max_sources: usize, side: u32) -> Self {
        Self {
            max_sources,
            side,
            ..Self::default()
        }
    }
}

impl Default for SunSearch {
    fn default() -> Self {
        Self {
            max_sources: 8,
            side: 16,
            search_side: 8,
            min_step_deg: 0.02,
            min_gain: 0.05,
            min_contrast: 20.0,
            research_every: 30,
            edge_pixels: 2000,
        }
    }
}

/// The tangent basis of `d`.
fn tangents(d: DVec3) -> (DVec3, DVec3) {
    let up = if d.z.abs() < 0.9 { DVec3::Z } else { DVec3::X };
    let u = d.cross(up).normalize();
    (u, d.cross(u))
}

/// One search's state: the frame, `λ`, the disks kept so far and their columns.
struct Search<'a> {
    light: &'a ShadowLight,
    scene: &'a Scene,
    frame: &'a Frame,
    lambda: f64,
    side: u32,
    kept: Vec<SourceColumn>,
    warm: Vec<f64>,
    evaluations: usize,
}

impl Search<'_> {
    /// `λ` chosen again with a disk at `direction`, `radius` beside the kept ones
    /// ([`ShadowLight::lambda_with`]), unless the settings fix it.
    fn relambda(&mut self, direction: DVec3, radius: f64) {
        if self.light.settings().lambda.is_some() {
            return;
        }
        let disk = Sun {
            direction,
            radius,
            radiance: DVec3::ZERO,
        };
        let column = self.light.column(self.scene, &disk, self.side);
        self.kept.push(column);
        self.lambda = self.light.lambda_with(self.frame, &self.kept);
        self.kept.pop();
    }

    /// `F` with a disk at `direction`, `radius` beside the kept ones, and the green solution.
    fn objective(&mut self, direction: DVec3, radius: f64) -> (f64, Vec<f64>) {
        self.evaluations += 1;
        let disk = Sun {
            direction,
            radius,
            radiance: DVec3::ZERO,
        };
        let column = self.light.column(self.scene, &disk, self.side);
        self.kept.push(column);
        let s = self
            .light
            .solve_channel(self.frame, 1, self.lambda, &self.kept, Some(&self.warm));
        self.kept.pop();
        // The next evaluation, at a nearby disk, starts from this one's support.
        self.warm.clone_from(&s.x);
        (s.objective, s.x)
    }

    /// Pattern search over the direction from `(d, f)` at `radius`, from `step` radians down to
    /// `min_step`.
    fn refine_direction(
        &mut self,
        mut d: DVec3,
        mut f: f64,
        radius: f64,
        mut step: f64,
        min_step: f64,
    ) -> (DVec3, f64) {
        while step >= min_step && !self.light.cancelled() {
            let (u, v) = tangents(d);
            let mut best: Option<(DVec3, f64)> = None;
            for t in [u, -u, v, -v] {
                let c = (d + t * step).normalize();
                let (fc, _) = self.objective(c, radius);
                if fc < f * (1.0 - 1e-9) && best.is_none_or(|(_, b)| fc < b) {
                    best = Some((c, fc));
                }
            }
            match best {
                Some((c, fc)) => (d, f) = (c, fc),
                None => step *= 0.5,
            }
        }
        (d, f)
    }

    /// Pattern search over `ln r` from `(r, f)` at direction `d`.
    fn refine_radius(&mut self, d: DVec3, mut r: f64, mut f: f64) -> (f64, f64) {
        let (lo, hi) = (
            SunSearch::MIN_RADIUS_DEG.to_radians(),
            SunSearch::MAX_RADIUS_DEG.to_radians(),
        );
        let mut step = 2f64.ln();
        while step >= 0.05 && !self.light.cancelled() {
            let mut best: Option<(f64, f64)> = None;
            for k in [-1.0, 1.0] {
                let c = (r.ln() + k * step).exp().clamp(lo, hi);
                if (c - r).abs() < 1e-12 {
                    continue;
                }
                let (fc, _) = self.objective(d, c);
                if fc < f * (1.0 - 1e-9) && best.is_none_or(|(_, b)| fc < b) {
                    best = Some((c, fc));
                }
            }
            match best {
                Some((c, fc)) => (r, f) = (c, fc),
                None => step *= 0.5,
            }
        }
        (r, f)
    }
}

impl ShadowLight {
    /// Solve camera frame `linear` for the light with the suns (and lamps) of the real
    /// occluders' shadows as disks of their own beside the cells (see the [module docs](self)),
    /// `scene` the scene model the observation was made in. The estimate's `radiance` is the
    /// cells' (the sky without the disks), its `suns` the disks with their radiance in camera
    /// units. `camera` is the one the observation was made with: the first search adds the
    /// pixels along the disks' shadow edges ([`SunSearch::edge_pixels`]).
    ///
    /// # Panics
    /// If `linear` is not of the observation's size.
    pub fn estimate_with_suns(
        &mut self,
        linear: &[[f32; 3]],
        camera: &Camera,
        scene: &Scene,
        search: &SunSearch,
    ) -> ShadowEstimate {
        let t0 = Instant::now();
        if self.found.searched && self.found.since < search.research_every {
            let (est, wanted) = self.estimate_between_searches(linear, search);
            if !wanted {
                return est;
            }
        }
        // The dome alone first: whether the frame determines the light, `λ`, and where to start.
        let (dome, frame) = self.estimate_frame(linear, &[]);
        if !dome.observable {
            return self.with_last_disks(dome, t0);
        }
        let lambda = dome.lambda;
        let base = self.solve_channel(&frame, 1, lambda, &[], None);
        let (mut disks, mut evaluations, mut lambda) =
            self.search(&frame, lambda, scene, search, base);
        if !disks.is_empty()
            && !self.found.edges_added
            && search.edge_pixels > 0
            && !self.cancelled()
        {
            // The pixels along the disks' shadow edges, then every disk refined again on them.
            let edges = edge_pixels(camera, scene, &disks, search.edge_pixels);
            self.found.edges_added = true;
            if self.add_pixels(camera, scene, &edges) > 0 {
                let columns = self.columns(scene, &disks, search.side);
                let (_, frame) = self.estimate_frame(linear, &columns);
                let polished = self.polish(&frame, scene, search, &mut disks);
                evaluations += polished.0;
                lambda = polished.1;
            }
        }
        if !disks.is_empty() {
            // The kept disks' `λ` (see `lambda_with`): the sky beside them is smoother.
            self.keep_lambda(lambda);
        }
        self.found.columns = self.columns(scene, &disks, search.side);
        self.found.disks = disks;
        self.found.searched = true;
        self.found.since = 0;
        let columns = self.found.columns.clone();
        let est = self.estimate_with(linear, &columns);
        self.found.residual = est.residual;
        self.with_disks(est, evaluations, t0)
    }

    /// The disks found so far (radiance unused).
    pub fn found_suns(&self) -> &[Sun] {
        &self.found.disks
    }

    /// Solve camera frame `linear` with the disks found so far (none before the first search:
    /// the dome alone), and say whether a search is due: none made yet, `search.research_every`
    /// updates since the last, or the residual grown by half since it. What the live lighting
    /// stage runs while a search goes on in the background (the search takes seconds, a frame
    /// milliseconds); [`ShadowLight::estimate_with_suns`] runs it between its own searches.
    ///
    /// # Panics
    /// If `linear` is not of the observation's size.
    pub fn estimate_between_searches(
        &mut self,
        linear: &[[f32; 3]],
        search: &SunSearch,
    ) -> (ShadowEstimate, bool) {
        let t0 = Instant::now();
        let columns = self.found.columns.clone();
        let est = self.estimate_with(linear, &columns);
        if !est.observable {
            return (self.with_last_disks(est, t0), false);
        }
        self.found.since += 1;
        let wanted = !self.found.searched
            || self.found.since >= search.research_every
            || est.residual > 1.5 * self.found.residual + 1e-3;
        (self.with_disks(est, 0, t0), wanted)
    }

    /// A frame that did not determine the light: the last disks at their last radiance beside
    /// the cells' last light.
    fn with_last_disks(&mut self, mut est: ShadowEstimate, t0: Instant) -> ShadowEstimate {
        est.extra_radiance.clone_from(&self.found.radiance);
        est.extra_radiance
            .resize(self.found.disks.len(), glam::Vec3::ZERO);
        self.with_disks(est, 0, t0)
    }

    /// `est` with its suns: the kept disks at the radiance solved for them.
    fn with_disks(
        &mut self,
        mut est: ShadowEstimate,
        evaluations: usize,
        t0: Instant,
    ) -> ShadowEstimate {
        if est.observable {
            self.found.radiance.clone_from(&est.extra_radiance);
        }
        est.suns = self
            .found
            .disks
            .iter()
            .zip(&est.extra_radiance)
            .map(|(d, l)| Sun {
                radiance: l.as_dvec3(),
                ..*d
            })
            .collect();
        est.sun_evaluations = evaluations;
        est.solve_ms = t0.elapsed().as_secs_f64() * 1e3;
        est
    }

    /// The greedy search of the module docs on the green channel of `frame` at `lambda`, from
    /// the dome-only solution `base`. Returns the kept disks, the objective evaluations made and the `λ` chosen with them.
    fn search(
        &self,
        frame: &Frame,
        lambda: f64,
        scene: &Scene,
        search: &SunSearch,
        base: super::solve::ChannelSolve,
    ) -> (Vec<Sun>, usize, f64) {
        let dome = self.dome_cells();
        let n = dome.len();
        let mut s = Search {
            light: self,
            scene,
            frame,
            lambda,
            side: search.search_side,
            kept: Vec::new(),
            warm: base.x.clone(),
            evaluations: 0,
        };
        let mut disks: Vec<Sun> = Vec::new();
        let mut current = base.objective;
        let mut sky = base.x;
        let mean_cell = dome.iter().map(|c| c.solid_angle).sum::<f64>() / n.max(1) as f64;
        let start_step = 0.5 * mean_cell.sqrt();
        let r0 = SUN_ANGULAR_RADIUS;
        let mut kept_lambda = lambda;
        for _ in 0..search.max_sources {
            if self.cancelled() {
                break;
            }
            // The brightest cells (radiance × solid angle) away from the disks kept.
            let mut order: Vec<usize> = (0..n)
                .filter(|&i| {
                    let c = dome[i].centre.as_dvec3().normalize();
                    sky[i] > 0.0
                        && disks
                            .iter()
                            .all(|d| d.direction.angle_between(c) > 2.0 * start_step)
                })
                .collect();
            order.sort_by(|&a, &b| {
                (sky[b] * dome[b].solid_angle).total_cmp(&(sky[a] * dome[a].solid_angle))
            });
            let mut best: Option<(DVec3, f64)> = None;
            for &i in order.iter().take(3) {
                let d = dome[i].centre.as_dvec3().normalize();
                let (f, _) = s.objective(d, r0);
                if best.is_none_or(|(_, b)| f < b) {
                    best = Some((d, f));
                }
            }
            let Some((d, _)) = best else { break };
            // λ with this disk in the system (the sky beside a sun is smooth), then the direction
            // from half a cell down to a quarter degree on the cheap columns, the radius, and the
            // direction again on the full columns (the penumbra's samples as the final trace's).
            let min_step = search.min_step_deg.to_radians();
            let coarse = 0.25f64.to_radians();
            s.relambda(d, r0);
            let (f, _) = s.objective(d, r0);
            let (d, f) = s.refine_direction(d, f, r0, start_step, coarse);
            let (r, _) = s.refine_radius(d, r0, f);
            s.side = search.side;
            s.relambda(d, r);
            let (f, _) = s.objective(d, r);
            let (d, f) = s.refine_direction(d, f, r, coarse, min_step);
            s.side = search.search_side;
            let (_, x) = s.objective(d, r);
            let sigma = x[n + s.kept.len()];
            let around: Vec<f64> = (0..n)
                .filter(|&i| {
                    dome[i].centre.as_dvec3().normalize().angle_between(d)
                        <= SunSearch::NEIGHBOURHOOD_DEG.to_radians()
                })
                .map(|i| x[i])
                .collect();
            let around = around.iter().sum::<f64>() / around.len().max(1) as f64;
            let gain = (current - f) / current.max(f64::MIN_POSITIVE);
            tracing::debug!(
                sun = disks.len(),
                elevation = d.z.asin().to_degrees(),
                radius = r.to_degrees(),
                gain,
                contrast = sigma / around.max(f64::MIN_POSITIVE),
                "sun candidate from the shadows"
            );
            // A disk that ends beside a kept one is that source again (its light split in two).
            let beside = disks
                .iter()
                .any(|k| k.direction.angle_between(d) < start_step.max(2.0 * (k.radius + r)));
            if gain < search.min_gain || sigma < search.min_contrast * around || beside {
                break;
            }
            let disk = Sun {
                direction: d,
                radius: r,
                radiance: DVec3::ZERO,
            };
            let column = self.column(scene, &disk, search.search_side);
            s.kept.push(column);
            s.warm.clone_from(&x);
            sky = x[..n].to_vec();
            current = f;
            kept_lambda = s.lambda;
            disks.push(disk);
        }
        (disks, s.evaluations, kept_lambda)
    }
}

impl ShadowLight {
    /// The transport of `disk` at every observed pixel, on `side²` directions: its column of the
    /// system ([`crate::sun::unshadowed_at`]). With bounces each channel adds the disk's bounced
    /// light as [`crate::sun`] does for the bundle's region: bounced light varies slowly with the
    /// light's direction, so it is that of the cells under the disk, each in proportion to the
    /// disk's solid angle in it, `Σ_c α_c (T_c + I_c − T_c)`, `α_c = |D ∩ c| / |c|`; the direct
    /// light and its shadow stay the disk's own.
    fn column(&self, scene: &Scene, disk: &Sun, side: u32) -> SourceColumn {
        let obs = self.observation();
        let direct = DVector::from_vec(crate::sun::unshadowed_at(scene, &obs.points, disk, side));
        let Some(rgb) = obs.bounced.as_deref() else {
            return SourceColumn([direct.clone(), direct.clone(), direct]);
        };
        let samples: Vec<DVec3> = disk.disk_samples(side.max(1)).collect();
        let per_sample = disk.solid_angle() / samples.len() as f64;
        let dome = self.dome();
        let mut alpha = DVector::zeros(dome.len());
        for d in &samples {
            if let Some(c) = dome.cell_of_f64(*d) {
                alpha[c as usize] += per_sample / dome.cells()[c as usize].solid_angle;
            }
        }
        let direct_cells = &obs.transport * &alpha;
        SourceColumn(std::array::from_fn(|c| {
            &direct + &rgb[c] * &alpha - &direct_cells
        }))
    }

    /// The columns of `disks` at the observed pixels, on `side²` directions each.
    fn columns(&self, scene: &Scene, disks: &[Sun], side: u32) -> Vec<SourceColumn> {
        disks.iter().map(|d| self.column(scene, d, side)).collect()
    }

    /// Each of `disks` refined again with the others in the system (after pixels were added):
    /// `λ`, the direction from a quarter degree down, the radius, the direction again. Returns the
    /// evaluations made and the `λ` chosen.
    fn polish(
        &self,
        frame: &Frame,
        scene: &Scene,
        search: &SunSearch,
        disks: &mut [Sun],
    ) -> (usize, f64) {
        let n = self.dome_cells().len();
        let mut s = Search {
            light: self,
            scene,
            frame,
            lambda: self.settings().lambda.unwrap_or(0.0),
            side: search.side,
            kept: Vec::new(),
            warm: vec![0.0; n],
            evaluations: 0,
        };
        let min_step = search.min_step_deg.to_radians();
        let coarse = 0.25f64.to_radians();
        for k in 0..disks.len() {
            s.kept = disks
                .iter()
                .enumerate()
                .filter(|(q, _)| *q != k)
                .map(|(_, d)| self.column(scene, d, search.side))
                .collect();
            s.warm = vec![0.0; n];
            let (d, r) = (disks[k].direction, disks[k].radius);
            s.relambda(d, r);
            let (f, _) = s.objective(d, r);
            let (d, f) = s.refine_direction(d, f, r, coarse, min_step);
            let (r, f) = s.refine_radius(d, r, f);
            let (d, _) = s.refine_direction(d, f, r, 4.0 * min_step, min_step);
            disks[k].direction = d;
            disks[k].radius = r;
        }
        let columns = self.columns(scene, disks, search.side);
        let lambda = match self.settings().lambda {
            Some(l) => l,
            None => self.lambda_with(frame, &columns),
        };
        (s.evaluations, lambda)
    }
}

/// Up to `max` camera pixels of the real scene in the penumbra of a 1° disk about each of
/// `disks` (partly shadowed from it by a real occluder): where the disks' shadow edges are,
/// with a margin for the direction's error. Thinned evenly when there are more.
fn edge_pixels(camera: &Camera, scene: &Scene, disks: &[Sun], max: usize) -> Vec<u32> {
    let (w, h) = camera.size();
    let origin = camera.position.as_vec3();
    let hits: Vec<(u32, crate::scene::SurfacePoint)> = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).filter_map(move |x| {
                let dir = camera.ray(glam::DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5))?;
                let hit = scene.intersect(origin, dir, false)?;
                (!matches!(hit.kind, SurfaceKind::Object(_))).then_some((y * w + x, hit))
            })
        })
        .collect();
    let points: Vec<crate::scene::SurfacePoint> = hits.iter().map(|h| h.1).collect();
    let mut edge = vec![false; hits.len()];
    for d in disks {
        let wide = Sun {
            radius: 1f64.to_radians().max(d.radius),
            ..*d
        };
        let t = crate::sun::unshadowed_at(scene, &points, &wide, 4);
        let omega = wide.solid_angle() / std::f64::consts::PI;
        for (k, p) in points.iter().enumerate() {
            let free = omega * p.normal.as_dvec3().dot(wide.direction).max(0.0);
            if free > 0.0 && t[k] > 0.02 * free && t[k] < 0.98 * free {
                edge[k] = true;
            }
        }
    }
    let picked: Vec<u32> = hits
        .iter()
        .zip(&edge)
        .filter(|(_, e)| **e)
        .map(|(h, _)| h.0)
        .collect();
    if picked.len() <= max {
        return picked;
    }
    (0..max).map(|k| picked[k * picked.len() / max]).collect()
}
