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
use crate::config::Pipeline;
use crate::env::Environment;
use crate::eval::accuracy::accuracy;
use crate::eval::synth::render_probe_near;
use crate::eval::truth::{Quadrature, TruthImages, render_with};
use crate::near::{NearFrames, Patch, RadianceMap, locate_lamps};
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

/// No light from beyond the room.
struct Dark;

impl Environment for Dark {
    fn radiance(&self, _: DVec3) -> DVec3 {
        DVec3::ZERO
    }
}

/// The two triangles of the quad `a b c d` (corners in order), of radiance `l`.
fn quad(a: DVec3, b: DVec3, c: DVec3, d: DVec3, l: DVec3) -> [Patch; 2] {
    [Patch::new(a, b, c, l), Patch::new(a, c, d, l)]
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
        out.extend(quad(a, b, b + up, a + up, l));
    }
    out.extend(quad(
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
        out.extend(quad(
            centre + c(-h, -h, 0.0),
            centre + c(h, -h, 0.0),
            centre + c(h, h, 0.0),
            centre + c(-h, h, 0.0),
            l,
        ));
    }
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
}

/// The `distant` and `map` rows of `room` (probe at `probe_at`) moved by `−offset` (the object
/// moved by `offset` across it), on `p`'s bundle `bundle`, the probe calibrated by `calib`.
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
    let probe = render_probe_near(&Dark, &room, calib, probe_at, 2);
    let q = Quadrature::new(&Dark, p.dome.spec().domain, 64)
        .expect("64 cells")
        .with_near(&room, sampling.truth_levels);
    let truth = render_with(&p.camera, &p.scene, &q, progress);
    let sampler = ProbeSampler::new(calib, &p.dome);
    let sample = |data: &[f32]| {
        sampler
            .sample(&ProbeFrame::Linear {
                width: calib.lens.width,
                height: calib.lens.height,
                data,
            })
            .expect("a frame of the probe's size")
            .radiance
    };
    let kept: Vec<u32> = (0..bundle.sources() as u32).collect();
    let bytes = bundle.bytes();
    let row = |model: &str, acc: crate::eval::accuracy::Accuracy| NearRow {
        model: model.into(),
        offset_m: offset.length(),
        rel_rmse_object: acc.rel_rmse_object,
        rel_rmse_shadow: acc.rel_rmse_shadow,
        sources: kept.len(),
        update_ms: 0.0,
        trace_s: 0.0,
        near_bytes: 0,
        bundle_bytes: bytes,
        unseen: 0,
        lamp_error_m: 0.0,
    };
    // Distant: the frame on the dome.
    let mut sums = BlendSums::default();
    let distant_ms = median_ms(|| {
        let weights = sample(&probe);
        blend_into(bundle, &weights, &kept, &mut sums);
    });
    let mut distant = row("distant", accuracy(bundle, &sums, &truth));
    distant.update_ms = distant_ms;
    let mut rows = vec![distant];
    rows.push(through_map(
        p,
        bundle,
        calib,
        (&room, probe_at),
        (&probe, &truth),
        sampling,
        "map",
        &row,
    ));
    if let Some(two) = sampling.two_views {
        let (given, lamps) = room.split_at(room.len() - two.lamp_patches);
        let centres: Vec<DVec3> = lamps
            .chunks(2)
            .map(|q| q.iter().map(Patch::centroid).sum::<DVec3>() / q.len() as f64)
            .collect();
        let second = render_probe_near(&Dark, &room, calib, probe_at + two.step, 2);
        let detector = SunDetector::new(calib, SunRule::lamps());
        let mut rest = Vec::new();
        let mut views = Vec::new();
        let mut sightings = Vec::new();
        for (frame, at) in [(&probe, probe_at), (&second, probe_at + two.step)] {
            let found = detector.detect_all(frame, 2 * centres.len().max(1), &mut rest);
            views.push((found.iter().map(|s| s.sun).collect(), at));
            sightings.push((found, frame, at));
        }
        let fixes = locate_lamps(&views).expect("two views from different positions");
        let mut mapped: Vec<Patch> = given.to_vec();
        for f in &fixes {
            // A horizontal square of the area both views saw (their mean).
            let area = (0..2)
                .map(|v| {
                    let (found, frame, at) = &sightings[v];
                    seen_area(&found[f.sources[v]], frame, calib, *at, f.position)
                })
                .sum::<f64>()
                / 2.0;
            let h = 0.5 * area.sqrt();
            let c = |x: f64, y: f64| f.position + DVec3::new(x, y, 0.0);
            let l = f.radiance;
            mapped.push(Patch::new(c(-h, -h), c(h, -h), c(h, h), l));
            mapped.push(Patch::new(c(-h, -h), c(h, h), c(-h, h), l));
        }
        let mut located = through_map(
            p,
            bundle,
            calib,
            (&mapped, probe_at),
            (&probe, &truth),
            sampling,
            "map-located",
            &row,
        );
        located.lamp_error_m = centres
            .iter()
            .map(|c| {
                fixes
                    .iter()
                    .map(|f| f.position.distance(*c))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        rows.push(located);
    }
    rows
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
    let lum = |i: usize| {
        f64::from(0.2126 * frame[3 * i] + 0.7152 * frame[3 * i + 1] + 0.0722 * frame[3 * i + 2])
    };
    let sky = f64::from(0.2126 * s.sky[0] + 0.7152 * s.sky[1] + 0.0722 * s.sky[2]);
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
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The `model` row of lighting `probe` (taken at `probe_at`) through the map of `patches`: their
/// frames traced once, each frame's radiances, the dome given what lies beyond the map.
#[allow(clippy::too_many_arguments)]
fn through_map(
    p: &Pipeline,
    bundle: &Bundle,
    calib: &ProbeCalib,
    (patches, probe_at): (&[Patch], DVec3),
    (probe, truth): (&[f32], &TruthImages),
    sampling: NearSampling,
    model: &str,
    row: &dyn Fn(&str, crate::eval::accuracy::Accuracy) -> NearRow,
) -> NearRow {
    let sampler = ProbeSampler::new(calib, &p.dome);
    let sample = |data: &[f32]| {
        sampler
            .sample(&ProbeFrame::Linear {
                width: calib.lens.width,
                height: calib.lens.height,
                data,
            })
            .expect("a frame of the probe's size")
            .radiance
    };
    let kept: Vec<u32> = (0..bundle.sources() as u32).collect();
    let map = RadianceMap::new(patches.to_vec(), calib, probe_at);
    let t0 = Instant::now();
    let frames: Vec<NearFrames> = patches
        .iter()
        .enumerate()
        .map(|(k, t)| NearFrames::render(&p.camera, &p.scene, bundle, t, sampling.side, k as u64))
        .collect();
    let trace_s = t0.elapsed().as_secs_f64();
    let mut sums = BlendSums::default();
    let map_ms = median_ms(|| {
        let radiance = map.radiance(probe);
        let beyond = sample(&map.beyond(probe));
        blend_into(bundle, &beyond, &kept, &mut sums);
        let sources: Vec<(&NearFrames, Vec3)> = frames
            .iter()
            .zip(&radiance)
            .map(|(f, l)| (f, l.as_vec3()))
            .collect();
        NearFrames::add_all(&sources, &mut sums);
    });
    let mut out = row(model, accuracy(bundle, &sums, truth));
    out.sources += patches.len();
    out.update_ms = map_ms;
    out.trace_s = trace_s;
    out.near_bytes = frames
        .iter()
        .map(|f| 4 * (f.object.len() + f.unshadowed.len() + f.shadow.len()) as u64)
        .sum();
    out.unseen = map.unseen();
    out
}
