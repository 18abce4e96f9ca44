//! Near light against the distant model (`relight bench near`, issue 30): a room of patches
//! around the scene, seen by the probe from where it stands.
//!
//! The truth renderer lights the scene by the room's patches ([`Quadrature::with_near`]); the
//! probe frame is what a fisheye at the probe's position sees of them
//! ([`crate::eval::synth::render_probe_near`]). From that one frame, two lights, each blended
//! with the bundle and scored by [`accuracy`]:
//! - `distant`: the frame sampled on the dome's cells, as relight does without a map (every
//!   probe pixel a direction at infinity);
//! - `map`: each patch's radiance from the frame ([`RadianceMap::radiance`]) times its frames
//!   ([`NearFrames`]) beside the dome, which gets the frame's pixels beyond the map;
//! - `map-located` (with [`TwoViews`]): the same, but the lamps are not given: they are found
//!   in space from this frame and a second one taken `step` away ([`locate_lamps`]), each a
//!   horizontal square of the area the two views saw, beside the room's given surfaces.
//!
//! Moving the object across the room is the room and the probe moved the other way (the camera
//! stays on the object): each row's `offset_m`.

use crate::blend::{BlendSums, tiled::blend_into};
use crate::bundle::Bundle;
use crate::calib::ProbeCalib;
use crate::color::luminance;
use crate::config::Pipeline;
use crate::env::Dark;
use crate::eval::accuracy::accuracy;
use crate::eval::synth::render_probe_near;
use crate::eval::truth::{Quadrature, TruthImages, render_with};
use crate::near::{
    NearFrames, Patch, RadianceMap, StereoSettings, View, first_patch, locate_lamps,
    mesh_from_points, room_points,
};
use crate::probe::{ProbeFrame, ProbeSampler};
use crate::sun::{SunDetector, SunRule};
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::time::Instant;

/// One row of `relight bench near`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NearRow {
    /// `distant` or `map`.
    pub model: String,
    /// How far the object stands from where it was, across the room (m).
    pub offset_m: f64,
    /// Relative RMSE of the object's radiance against the truth.
    pub rel_rmse_object: f64,
    /// Relative RMSE of the shadow ratio over the shadowed ground.
    pub rel_rmse_shadow: f64,
    /// Light sources blended: the dome's cells, and for `map` the patches beside them.
    pub sources: usize,
    /// Per lighting update: the probe frame to light (sampling, or the map's solve) and the
    /// blend with the patches' frames added, ms (the median of 7).
    pub update_ms: f64,
    /// Time to trace the patches' frames (once per scene), s; 0 for `distant`.
    pub trace_s: f64,
    /// Bytes of the patches' frames (f32), beside the bundle's.
    pub near_bytes: u64,
    /// The bundle file's bytes (the dome's frames).
    pub bundle_bytes: u64,
    /// Patches the probe does not see (filled from neighbours).
    pub unseen: usize,
    /// `map-located`: the largest distance from a true lamp's centre to the nearest located one
    /// (m); 0 otherwise.
    pub lamp_error_m: f64,
}

/// The lamps located from two probe views instead of given (`map-located` rows).
#[derive(Debug, Clone, Copy)]
pub struct TwoViews {
    /// The second view's position, from the first (m).
    pub step: DVec3,
    /// The room's last patches that are lamps, two triangles (a parallelogram) each: they are
    /// left out of the map and located instead.
    pub lamp_patches: usize,
}

/// The synthetic room around the shadows scene (`pipelines/shadows.toml`): 4 × 4.8 m, 2.5 m
/// high (the floor is the scene's ground), four walls of different colours, a ceiling, and two
/// 20 cm lamps facing down 1.3 and 1.6 m up, 1.0–1.1 m from the stool (patches 10–13).
pub fn synthetic_room() -> Vec<Patch> {
    let (x0, x1, y0, y1, z1) = (-2.0, 2.0, -2.6, 2.2, 2.5);
    let c = DVec3::new;
    let mut out = Vec::new();
    let walls = [
        ([c(x0, y0, 0.0), c(x1, y0, 0.0)], c(0.30, 0.28, 0.25)),
        ([c(x0, y1, 0.0), c(x1, y1, 0.0)], c(0.20, 0.30, 0.45)),
        ([c(x0, y0, 0.0), c(x0, y1, 0.0)], c(0.45, 0.30, 0.20)),
        ([c(x1, y0, 0.0), c(x1, y1, 0.0)], c(0.25, 0.35, 0.25)),
    ];
    let up = c(0.0, 0.0, z1);
    for ([a, b], l) in walls {
        out.extend(Patch::quad(a, b, b + up, a + up, l));
    }
    out.extend(Patch::quad(
        c(x0, y0, z1),
        c(x1, y0, z1),
        c(x1, y1, z1),
        c(x0, y1, z1),
        DVec3::splat(0.5),
    ));
    for (centre, l) in [
        (c(0.8, 0.5, 1.6), c(40.0, 36.0, 30.0)),
        (c(-0.9, -0.6, 1.3), c(30.0, 30.0, 34.0)),
    ] {
        let h = 0.1;
        out.extend(Patch::quad(
            centre + c(-h, -h, 0.0),
            centre + c(h, -h, 0.0),
            centre + c(h, h, 0.0),
            centre + c(-h, h, 0.0),
            l,
        ));
    }
    out
}

/// [`synthetic_room`] with texture for the two-view reconstruction (`near::room_points`): its
/// walls and ceiling cut into cells of about `cell` m, each of its surface's colour times
/// `0.55 + 0.9 u` (`u` a hash of the cell in [0, 1)), so that where four cells meet the probe sees
/// a corner; the two lamps as in the plain room (its last [`SYNTHETIC_LAMP_PATCHES`] patches).
pub fn textured_room(cell: f64) -> Vec<Patch> {
    let plain = synthetic_room();
    let (surfaces, lamps) = plain.split_at(plain.len() - SYNTHETIC_LAMP_PATCHES);
    let mut out = Vec::new();
    for (k, q) in surfaces.chunks(2).enumerate() {
        // Each surface is the quad a b c d: triangles (a, b, c) and (a, c, d).
        let [a, b, _] = q[0].corners;
        let d = q[1].corners[2];
        let (u, v) = (b - a, d - a);
        let (nu, nv) = (
            (u.length() / cell).round().max(1.0) as u32,
            (v.length() / cell).round().max(1.0) as u32,
        );
        for i in 0..nu {
            for j in 0..nv {
                let at = |x: u32, y: u32| {
                    a + u * (f64::from(x) / f64::from(nu)) + v * (f64::from(y) / f64::from(nv))
                };
                let (h, _) =
                    crate::rng::unit_pair(crate::rng::hash4(30, k as u64, i.into(), j.into()));
                let l = q[0].radiance * (0.55 + 0.9 * h);
                out.extend(Patch::quad(
                    at(i, j),
                    at(i + 1, j),
                    at(i + 1, j + 1),
                    at(i, j + 1),
                    l,
                ));
            }
        }
    }
    out.extend_from_slice(lamps);
    out
}

/// The synthetic room's lamps: its last patches, two triangles each.
pub const SYNTHETIC_LAMP_PATCHES: usize = 4;

/// Where the probe stands in the synthetic room: 0.8 m up, 0.6 m from the stool.
pub const PROBE_POSITION: DVec3 = DVec3::new(0.35, 0.55, 0.8);

/// The patches' frames' samples per side ([`NearFrames::render`]) and the truth's sub-triangle
/// levels ([`Quadrature::with_near`]).
#[derive(Debug, Clone, Copy)]
pub struct NearSampling {
    /// Samples per side of a patch per pixel.
    pub side: u32,
    /// Midpoint subdivisions of each patch for the truth.
    pub truth_levels: u32,
    /// Also the `map-located` row.
    pub two_views: Option<TwoViews>,
    /// Also the `map-reconstructed` row: the whole room's geometry from the probe frame and a
    /// second one taken this far away ([`room_points`], [`mesh_from_points`]), nothing given.
    pub reconstruct: Option<DVec3>,
}

/// The `distant` and `map` rows (and with [`NearSampling::two_views`] the `map-located` one) of
/// `room` (probe at `probe_at`) moved by `−offset` (the object moved by `offset` across it), on
/// `p`'s bundle `bundle`, the probe calibrated by `calib`.
pub fn measure(
    p: &Pipeline,
    bundle: &Bundle,
    calib: &ProbeCalib,
    (room, probe_at): (&[Patch], DVec3),
    offset: DVec3,
    sampling: NearSampling,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<NearRow> {
    let room: Vec<Patch> = room
        .iter()
        .map(|t| Patch {
            corners: t.corners.map(|c| c - offset),
            ..*t
        })
        .collect();
    let probe_at = probe_at - offset;
    let q = Quadrature::new(&Dark, p.dome.spec().domain, 64)
        .expect("64 cells")
        .with_near(&room, sampling.truth_levels);
    let lit = Lit {
        p,
        bundle,
        calib,
        sampler: ProbeSampler::new(calib, &p.dome),
        kept: (0..bundle.sources() as u32).collect(),
        truth: render_with(&p.camera, &p.scene, &q, progress),
        probe: render_probe_near(&Dark, &room, calib, probe_at, 2),
        probe_at,
        offset: offset.length(),
        side: sampling.side,
    };
    let mut rows = vec![lit.distant(), lit.through_map(&room, "map")];
    if let Some(two) = sampling.two_views {
        rows.push(lit.located(&room, two));
    }
    if let Some(step) = sampling.reconstruct {
        rows.push(lit.reconstructed(&room, step));
    }
    rows
}

/// One position of the room: the truth, the probe frame and what scoring a light needs.
struct Lit<'a> {
    p: &'a Pipeline,
    bundle: &'a Bundle,
    calib: &'a ProbeCalib,
    sampler: ProbeSampler,
    /// Every source of the bundle (all cells blended).
    kept: Vec<u32>,
    truth: TruthImages,
    /// The probe frame at `probe_at`.
    probe: Vec<f32>,
    probe_at: DVec3,
    /// How far the object moved (m).
    offset: f64,
    /// Samples per side of a patch in its frames.
    side: u32,
}

impl Lit<'_> {
    /// A linear probe frame on the dome's cells.
    fn sample(&self, data: &[f32]) -> Vec<Vec3> {
        self.sampler
            .sample(&ProbeFrame::Linear {
                width: self.calib.lens.width,
                height: self.calib.lens.height,
                data,
            })
            .expect("a frame of the probe's size")
            .radiance
    }

    /// The row of `model` whose update made `sums` in `update_ms`.
    fn row(&self, model: &str, sums: &BlendSums, update_ms: f64) -> NearRow {
        let acc = accuracy(self.bundle, sums, &self.truth);
        NearRow {
            model: model.into(),
            offset_m: self.offset,
            rel_rmse_object: acc.rel_rmse_object,
            rel_rmse_shadow: acc.rel_rmse_shadow,
            sources: self.kept.len(),
            update_ms,
            trace_s: 0.0,
            near_bytes: 0,
            bundle_bytes: self.bundle.bytes(),
            unseen: 0,
            lamp_error_m: 0.0,
        }
    }

    /// The frame on the dome, every probe pixel at infinity.
    fn distant(&self) -> NearRow {
        let mut sums = BlendSums::default();
        let ms = median_ms(|| {
            let weights = self.sample(&self.probe);
            blend_into(self.bundle, &weights, &self.kept, &mut sums);
        });
        self.row("distant", &sums, ms)
    }

    /// The `model` row of lighting the probe frame through the map of `patches`: their frames
    /// traced once, each frame's radiances, the dome given what lies beyond the map.
    fn through_map(&self, patches: &[Patch], model: &str) -> NearRow {
        let (p, bundle) = (self.p, self.bundle);
        let map = RadianceMap::new(patches.to_vec(), self.calib, self.probe_at);
        let t0 = Instant::now();
        let frames: Vec<NearFrames> = patches
            .iter()
            .enumerate()
            .map(|(k, t)| NearFrames::render(&p.camera, &p.scene, bundle, t, self.side, k as u64))
            .collect();
        let trace_s = t0.elapsed().as_secs_f64();
        let mut sums = BlendSums::default();
        let ms = median_ms(|| {
            let radiance = map.radiance(&self.probe);
            let beyond = self.sample(&map.beyond(&self.probe));
            blend_into(bundle, &beyond, &self.kept, &mut sums);
            let sources: Vec<(&NearFrames, Vec3)> = frames
                .iter()
                .zip(&radiance)
                .map(|(f, l)| (f, l.as_vec3()))
                .collect();
            NearFrames::add_all(&sources, &mut sums);
        });
        NearRow {
            sources: self.kept.len() + patches.len(),
            trace_s,
            near_bytes: frames
                .iter()
                .map(|f| 4 * (f.object.len() + f.unshadowed.len() + f.shadow.len()) as u64)
                .sum(),
            unseen: map.unseen(),
            ..self.row(model, &sums, ms)
        }
    }

    /// The `map-located` row: `room`'s last `two.lamp_patches` patches (its lamps) left out of
    /// the map and found from the probe frame and a second one `two.step` away instead, each a
    /// horizontal square of the area both views saw.
    fn located(&self, room: &[Patch], two: TwoViews) -> NearRow {
        let (given, lamps) = room.split_at(room.len() - two.lamp_patches);
        let centres: Vec<DVec3> = lamps
            .chunks(2)
            .map(|q| q.iter().map(Patch::centroid).sum::<DVec3>() / q.len() as f64)
            .collect();
        let second_at = self.probe_at + two.step;
        let second = render_probe_near(&Dark, room, self.calib, second_at, 2);
        let (squares, fixes) = self.lamp_squares(&second, second_at, 2 * centres.len().max(1));
        let mut mapped: Vec<Patch> = given.to_vec();
        mapped.extend(squares);
        let lamp_error_m = centres
            .iter()
            .map(|c| {
                fixes
                    .iter()
                    .map(|f| f.position.distance(*c))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        NearRow {
            lamp_error_m,
            ..self.through_map(&mapped, "map-located")
        }
    }

    /// The lamps found in this frame and `second` (taken at `second_at`; at most `max` sources a
    /// view), each a horizontal square of the area the two views saw, and the fixes.
    fn lamp_squares(
        &self,
        second: &[f32],
        second_at: DVec3,
        max: usize,
    ) -> (Vec<Patch>, Vec<crate::near::LampFix>) {
        let detector = SunDetector::new(self.calib, SunRule::lamps());
        let mut rest = Vec::new();
        let sightings: Vec<_> = [(&self.probe[..], self.probe_at), (second, second_at)]
            .into_iter()
            .map(|(frame, at)| {
                let found = detector.detect_all(frame, max, &mut rest);
                (found, frame, at)
            })
            .collect();
        let views: Vec<_> = sightings
            .iter()
            .map(|(found, _, at)| (found.iter().map(|s| s.sun).collect(), *at))
            .collect();
        let fixes = locate_lamps(&views).expect("two views from different positions");
        let mut squares = Vec::new();
        for f in &fixes {
            let area = (0..2)
                .map(|v| {
                    let (found, frame, at) = &sightings[v];
                    seen_area(&found[f.sources[v]], frame, self.calib, *at, f.position)
                })
                .sum::<f64>()
                / 2.0;
            let h = 0.5 * area.sqrt();
            let c = |x: f64, y: f64| f.position + DVec3::new(x, y, 0.0);
            squares.extend(Patch::quad(
                c(-h, -h),
                c(h, -h),
                c(h, h),
                c(-h, h),
                f.radiance,
            ));
        }
        (squares, fixes)
    }
}

impl Lit<'_> {
    /// The `map-reconstructed` row: the map over the room that two views of `room` (this frame's
    /// and one taken `step` away) give, no geometry given: the corners' mesh ([`room_points`],
    /// [`mesh_from_points`]) and the lamps located from their blobs ([`locate_lamps`]) in place of
    /// the mesh's triangles at them; its pixels beyond go to the dome. `lamp_error_m` is the
    /// median depth error of the mesh's points along the first view's rays.
    fn reconstructed(&self, room: &[Patch], step: DVec3) -> NearRow {
        let second_at = self.probe_at + step;
        let second = render_probe_near(&Dark, room, self.calib, second_at, 2);
        let s = StereoSettings::default();
        let found = room_points(
            View {
                frame: &self.probe,
                lens: &self.calib.lens,
                position: self.probe_at,
                to_scene: self.calib.to_scene,
            },
            View {
                frame: &second,
                lens: &self.calib.lens,
                position: second_at,
                to_scene: self.calib.to_scene,
            },
            &s,
        )
        .expect("two views from different positions, frames of the probe's size");
        // The lamps as the two views' blobs place them (a corner mesh catches a lamp's corners,
        // not always all four); the mesh's triangles at a lamp give way to its square.
        let (squares, fixes) = self.lamp_squares(&second, second_at, 8);
        let mut mesh: Vec<Patch> = mesh_from_points(&found.points, self.probe_at, &s)
            .into_iter()
            .filter(|t| {
                fixes.iter().zip(squares.chunks(2)).all(|(f, q)| {
                    let reach = q[0].bounding_sphere().1 + 0.05;
                    t.corners.iter().all(|c| c.distance(f.position) > reach)
                })
            })
            .collect();
        mesh.extend(squares);
        let mut off: Vec<f64> = found
            .points
            .iter()
            .map(|p| {
                let d = (p.position - self.probe_at).normalize();
                first_patch(room, self.probe_at, d).map_or(f64::INFINITY, |(_, t)| {
                    (p.position.distance(self.probe_at) - t).abs()
                })
            })
            .collect();
        off.sort_by(f64::total_cmp);
        NearRow {
            lamp_error_m: off.get(off.len() / 2).copied().unwrap_or(f64::NAN),
            ..self.through_map(&mesh, "map-reconstructed")
        }
    }
}

/// The area (m²) of a horizontal lamp at `lamp` that probe frame `frame`, taken at `at`, saw as
/// `s`: the blob's solid angle `Ω = Σ_p f_p ω_p`, each pixel's fraction `f_p` of the lamp its
/// luminance's excess over the local sky against the brightest pixel's, times `r² / |cos θ|`
/// with `θ` the view's angle to the vertical.
fn seen_area(
    s: &crate::sun::SunSighting,
    frame: &[f32],
    calib: &ProbeCalib,
    at: DVec3,
    lamp: DVec3,
) -> f64 {
    let w = calib.lens.width;
    let lum = |i: usize| f64::from(luminance(Vec3::from_slice(&frame[3 * i..3 * i + 3])));
    let sky = f64::from(luminance(Vec3::from(s.sky)));
    let peak = s
        .pixels
        .iter()
        .map(|&p| lum(p as usize))
        .fold(0.0, f64::max);
    if peak <= sky {
        return 0.0;
    }
    let omega: f64 = s
        .pixels
        .iter()
        .map(|&p| {
            let f = ((lum(p as usize) - sky) / (peak - sky)).clamp(0.0, 1.0);
            f * calib.lens.pixel_solid_angle(p % w, p / w)
        })
        .sum();
    let to = lamp - at;
    omega * to.length_squared() / (to.z.abs() / to.length()).max(1e-3)
}

/// Updates timed per row; the median is reported.
const TIMED_UPDATES: usize = 7;

/// The median wall time of [`TIMED_UPDATES`] runs of `update`, ms.
fn median_ms(mut update: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..TIMED_UPDATES)
        .map(|_| {
            let t0 = Instant::now();
            update();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    crate::eval::demo::median(&mut t)
}
