//! A room's geometry from two probe views (paper §2.1, steps 1–3): corner features in each
//! fisheye frame, matched across the views, triangulated, and a triangle mesh over them.
//!
//! 1. **Features**: Shi–Tomasi corners — the smaller eigenvalue of the structure tensor
//!    `Σ_w ∇I ∇Iᵀ` of the log-luminance `I = ln(Y + ε)` (an HDR frame's lamps and shadowed walls on
//!    one scale) over a 5×5 window (`kornia_imgproc::features::gftt_response`), local maxima above
//!    [`StereoSettings::quality`] of the strongest, at least [`StereoSettings::min_distance_px`]
//!    apart, strongest first. The response peaks beside a corner, not on it (about two pixels
//!    off on a real photo's board corners): each is refined to where every gradient `g(p)` in a
//!    window around it is orthogonal to `p − q`, `q = (Σ g gᵀ)⁻¹ Σ g gᵀ p` (OpenCV's
//!    `cornerSubPix`, the board detector's refinement, kept within its window of the peak).
//! 2. **Matching along the epipolar curves**: in ray space the epipolar constraint of two
//!    calibrated fisheyes is that the two rays meet. A corner `a` of view A (ray `A + s·dₐ`) may
//!    match a corner `b` of view B (`B + t·d_b`) only if their closest approach is in front of
//!    both (`s, t > 0`), their gap is below [`StereoSettings::max_gap_px`] pixels there, and they
//!    part by at least [`StereoSettings::min_parallax_deg`] (else the depth is not determined).
//!    Among those, the one whose 7×7 log-luminance window correlates best (normalized
//!    cross-correlation, B's window warped by the plane through the two rays' meeting point that
//!    faces A: a view turned, or a fisheye's image turned with the azimuth, compares as the
//!    surface would look) is the match, if it correlates at least [`StereoSettings::min_ncc`], is
//!    clearly better than the second ([`StereoSettings::ratio`]), and `a` is in turn the best of
//!    `b`'s candidates (mutual).
//! 3. **Triangulation** at the midpoint of the closest approach, with the depth's uncertainty
//!    `σ_r ≈ r² δ / (b sin γ)` (`δ` the pixel's angular size, `b` the baseline, `γ` the angle
//!    between the baseline and the view): a matched point with `σ_r` above
//!    [`StereoSettings::max_sigma`] of its distance is refused as an outlier, and so is one whose
//!    distance fewer than [`SUPPORT`] of its [`NEIGHBOURS`] nearest share (within
//!    [`StereoSettings::max_depth_ratio`]): a corner matched to a look-alike further along its
//!    epipolar curve (a checkerboard's, a tiled wall's next repeat) meets the other ray at a
//!    depth nothing around it has.
//! 4. **Mesh** ([`mesh_from_points`]): the Delaunay triangulation of the points in view A's
//!    fisheye image, each triangle lifted to 3D; a triangle across a depth discontinuity (its
//!    corners' distances from A differing by more than [`StereoSettings::max_depth_ratio`]) or
//!    with an edge longer than [`StereoSettings::max_edge_m`] is left out: the map then leaves its
//!    pixels to the dome rather than invent a surface.

use super::Patch;
use super::triangulate::closest_points;
use crate::calib::marker::corners::{Gray, SMOOTHING, refine_within};
use crate::color::luminance;
use crate::lens::Lens;
use glam::{DMat3, DVec2, DVec3, Vec3};

/// What [`room_points`] and [`mesh_from_points`] take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoSettings {
    /// Most corners per view.
    pub max_corners: usize,
    /// A corner's response at least this fraction of the strongest.
    pub quality: f32,
    /// Corners at least this many pixels apart.
    pub min_distance_px: f64,
    /// The largest gap between two matched rays, in view A's pixels at the point's distance
    /// (`gap ≤ max_gap_px · δ · r`, `δ` the pixel's angular size): what the corners' sub-pixel
    /// error and the views' calibration leave, in the lens's own units.
    pub max_gap_px: f64,
    /// The smallest angle between two matched rays (degrees).
    pub min_parallax_deg: f64,
    /// The smallest normalized cross-correlation of a match.
    pub min_ncc: f64,
    /// The best candidate's `1 − ncc` at most this fraction of the second's.
    pub ratio: f64,
    /// The largest depth uncertainty `σ_r / r` of a kept point.
    pub max_sigma: f64,
    /// A mesh triangle's corners' distances from view A within this ratio; and a point's
    /// distance within it of at least [`SUPPORT`] of its [`NEIGHBOURS`] nearest in view A's
    /// image.
    pub max_depth_ratio: f64,
    /// A mesh triangle's longest edge (m).
    pub max_edge_m: f64,
}

impl Default for StereoSettings {
    fn default() -> Self {
        Self {
            max_corners: 600,
            quality: 0.001,
            min_distance_px: 5.0,
            max_gap_px: 2.0,
            min_parallax_deg: 2.0,
            min_ncc: 0.8,
            ratio: 0.6,
            max_sigma: 0.08,
            max_depth_ratio: 1.25,
            max_edge_m: 1.5,
        }
    }
}

/// One view: its linear frame (RGB interleaved, the lens's size), its lens, where the camera
/// stood (scene frame, m) and how it was turned (its camera frame → the scene's). A probe moved
/// between two marked spots keeps its calibration's lens and `to_scene`; two probes, or a camera
/// turned between the shots, give each view its own.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The frame.
    pub frame: &'a [f32],
    /// The lens that took it.
    pub lens: &'a Lens,
    /// The camera's position.
    pub position: DVec3,
    /// Camera frame → scene frame.
    pub to_scene: DMat3,
}

/// A corner of one view: its pixel position (pixel centres at `+0.5`) and response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// Pixel coordinates.
    pub at: DVec2,
    /// Shi–Tomasi response.
    pub response: f32,
}

/// A point of the room found in both views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomPoint {
    /// Where, scene frame (m).
    pub position: DVec3,
    /// The corner in view A.
    pub in_a: DVec2,
    /// The gap between the two rays at their closest approach (m).
    pub gap: f64,
    /// The depth's standard uncertainty from one pixel's direction error (m).
    pub sigma: f64,
    /// The windows' normalized cross-correlation.
    pub ncc: f64,
}

/// What [`room_points`] found, and what it refused.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoReport {
    /// Corners per view.
    pub corners: [usize; 2],
    /// The points matched and kept.
    pub points: Vec<RoomPoint>,
    /// Corners of A with no candidate on their epipolar curve, or none that correlates.
    pub unmatched: usize,
    /// Matches refused as ambiguous (a second candidate nearly as good: the ratio test).
    pub ambiguous: usize,
    /// Matches refused because the corner of B prefers another of A.
    pub not_mutual: usize,
    /// Matches refused as too uncertain in depth (`σ_r / r` above the settings').
    pub uncertain: usize,
    /// Points refused because their distance disagrees with their neighbours' (a corner matched
    /// to a look-alike on its epipolar curve: a board's or a tiled wall's repeated pattern).
    pub inconsistent: usize,
}

/// How many of a point's nearest (in view A's image) judge its distance.
pub const NEIGHBOURS: usize = 6;

/// How many of them must agree with it: two, so that a point at a room's edge, whose nearest
/// lie partly on the other wall, keeps the support of its own wall's (measured: the synthetic
/// room's test loses 3 of 50 points to it, every real board pair 6–17 look-alikes; with three
/// the synthetic room lost 6 of 46 before the warped windows, with one the look-alikes stay).
/// Judged in one pass, by neighbours that may themselves go.
pub const SUPPORT: usize = 2;

/// Why two views give no geometry.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StereoError {
    /// The probe did not move.
    #[error(
        "the two probe views are {0:.3} m apart: the room's depth needs a baseline (move the \
         probe by at least a tenth of the room's size between the two frames)"
    )]
    NoBaseline(f64),
    /// A frame is not of the calibration's size.
    #[error("a probe frame holds {got} values where the calibration's {w}x{h} needs {want}")]
    FrameSize {
        /// Values given.
        got: usize,
        /// Values needed.
        want: usize,
        /// Width.
        w: u32,
        /// Height.
        h: u32,
    },
}

/// Half the side of the correlation window (7×7).
const WINDOW: i64 = 3;

/// Half the side of a corner's refinement window (pixels): the board detector's
/// ([`crate::calib::marker::corners::WINDOW`]).
const REFINE_WINDOW: i32 = crate::calib::marker::corners::WINDOW;

/// The log-luminance `ln(Y + 10⁻⁴)` of a linear RGB `frame`, one value per pixel: what
/// [`corners`] and the matching's correlation work on.
pub fn log_luminance(frame: &[f32]) -> Vec<f32> {
    frame
        .chunks_exact(3)
        .map(|c| (luminance(Vec3::new(c[0], c[1], c[2])).max(0.0) + 1e-4).ln())
        .collect()
}

/// Shi–Tomasi corners of `image` (one value per pixel, the lens's size) inside the lens.
pub fn corners(image: &[f32], lens: &Lens, s: &StereoSettings) -> Vec<Corner> {
    use kornia_image::{Image, ImageSize};
    let (w, h) = (lens.width as usize, lens.height as usize);
    let size = ImageSize {
        width: w,
        height: h,
    };
    let (Ok(src), Ok(mut dst)) = (
        Image::<f32, 1>::new(size, image.to_vec()),
        Image::<f32, 1>::new(size, vec![0.0; w * h]),
    ) else {
        return Vec::new();
    };
    if kornia_imgproc::features::gftt_response(&src, &mut dst, 3, 5, false).is_err() {
        return Vec::new();
    }
    let r = dst.as_slice();
    let smooth = Gray {
        width: w,
        height: h,
        v: image.to_vec(),
    }
    .smoothed(SMOOTHING);
    // A corner needs its correlation window and its 5×5 tensor window inside the lens.
    let margin = (WINDOW + 3) as usize;
    let inside = |x: usize, y: usize| {
        let corners = [
            (x - margin, y - margin),
            (x + margin, y - margin),
            (x - margin, y + margin),
            (x + margin, y + margin),
        ];
        corners.iter().all(|&(cx, cy)| {
            lens.unproject(DVec2::new(cx as f64 + 0.5, cy as f64 + 0.5))
                .is_some()
        })
    };
    let best = r.iter().copied().fold(0.0f32, f32::max);
    let mut found: Vec<Corner> = (margin..h.saturating_sub(margin))
        .flat_map(|y| (margin..w.saturating_sub(margin)).map(move |x| (x, y)))
        .filter(|&(x, y)| r[y * w + x] > s.quality * best && best > 0.0)
        // A local maximum of its 3×3 neighbourhood.
        .filter(|&(x, y)| {
            let c = r[y * w + x];
            (0..9).all(|k| {
                let (dx, dy) = (k % 3, k / 3);
                k == 4 || r[(y + dy - 1) * w + x + dx - 1] < c
            })
        })
        .filter_map(|(x, y)| {
            // The response peaks up to two pixels off the corner (at a checkerboard's
            // x-junction four peaks surround the saddle, where the gradient vanishes): the
            // corner is where every gradient around it is orthogonal to the way to it.
            let start = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            let at = refine_within(&smooth, start, REFINE_WINDOW, f64::from(REFINE_WINDOW))?;
            // The refined corner's windows inside the image and the lens.
            let (fx, fy) = (at.x.floor(), at.y.floor());
            let m = margin as f64;
            if fx < m || fy < m || fx + m >= w as f64 || fy + m >= h as f64 {
                return None;
            }
            inside(fx as usize, fy as usize).then_some(())?;
            Some(Corner {
                at,
                response: r[y * w + x],
            })
        })
        .collect();
    found.sort_by(|a, b| b.response.total_cmp(&a.response));
    let mut kept: Vec<Corner> = Vec::new();
    for c in found {
        if kept.len() == s.max_corners {
            break;
        }
        if kept
            .iter()
            .all(|k| k.at.distance(c.at) >= s.min_distance_px)
        {
            kept.push(c);
        }
    }
    kept
}

/// The rays (scene frame) through view `v`'s 7×7 window around `at`: the window's pixel
/// centres, row by row; `None` if one is outside the lens.
fn window_rays(v: &View<'_>, at: DVec2) -> Option<Vec<DVec3>> {
    let (x, y) = (at.x.floor(), at.y.floor());
    (-WINDOW..=WINDOW)
        .flat_map(|dy| (-WINDOW..=WINDOW).map(move |dx| (dx, dy)))
        .map(|(dx, dy)| {
            let px = DVec2::new(x + dx as f64 + 0.5, y + dy as f64 + 0.5);
            v.lens.unproject(px).map(|d| (v.to_scene * d).normalize())
        })
        .collect()
}

/// `image`'s value at pixel position `p` (centres at `+0.5`), bilinear; `None` off the image.
fn bilinear(image: &[f32], w: usize, h: usize, p: DVec2) -> Option<f64> {
    let (x, y) = (p.x - 0.5, p.y - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    if x0 < 0.0 || y0 < 0.0 || x0 + 1.0 >= w as f64 || y0 + 1.0 >= h as f64 {
        return None;
    }
    let (fx, fy) = (x - x0, y - y0);
    let (i, j) = (x0 as usize, y0 as usize);
    let v = |i: usize, j: usize| f64::from(image[j * w + i]);
    Some(
        v(i, j) * (1.0 - fx) * (1.0 - fy)
            + v(i + 1, j) * fx * (1.0 - fy)
            + v(i, j + 1) * (1.0 - fx) * fy
            + v(i + 1, j + 1) * fx * fy,
    )
}

/// The normalized cross-correlation of view A's 7×7 window at `pa` (its rays `rays`) with what
/// view B sees of the same patch of surface, if that patch is the plane through `x` facing A:
/// each of A's rays meets the plane, and B's image is read (bilinear) where that point falls.
/// So a view turned, or a corner seen from another side (a fisheye's image turns with the
/// azimuth), is compared as the surface would look, not as two unrotated windows.
fn ncc_through_plane(
    (a, la, pa, rays): (&View<'_>, &[f32], DVec2, &[DVec3]),
    (b, lb): (&View<'_>, &[f32]),
    x: DVec3,
) -> f64 {
    let wa = a.lens.width as usize;
    let (wb, hb) = (b.lens.width as usize, b.lens.height as usize);
    let normal = (x - a.position).normalize();
    let depth = normal.dot(x - a.position);
    let to_b = b.to_scene.transpose();
    let (ax, ay) = (pa.x as i64, pa.y as i64);
    let n = ((2 * WINDOW + 1) * (2 * WINDOW + 1)) as f64;
    let (mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (k, r) in rays.iter().enumerate() {
        let (dx, dy) = (
            k as i64 % (2 * WINDOW + 1) - WINDOW,
            k as i64 / (2 * WINDOW + 1) - WINDOW,
        );
        let along = normal.dot(*r);
        if along <= 1e-6 {
            return 0.0;
        }
        let y = a.position + *r * (depth / along);
        let Some(v) = b
            .lens
            .project(to_b * (y - b.position))
            .and_then(|q| bilinear(lb, wb, hb, q))
        else {
            return 0.0;
        };
        let u = f64::from(la[((ay + dy) as usize) * wa + (ax + dx) as usize]);
        sa += u;
        sb += v;
        saa += u * u;
        sbb += v * v;
        sab += u * v;
    }
    let cov = sab - sa * sb / n;
    let va = saa - sa * sa / n;
    let vb = sbb - sb * sb / n;
    if va <= 1e-12 || vb <= 1e-12 {
        return 0.0;
    }
    cov / (va * vb).sqrt()
}

/// The room's points seen by both views, matched as the [module docs](self) say.
///
/// # Errors
/// [`StereoError`] when the views are at one place or a frame is not of its lens's size.
pub fn room_points(
    a: View<'_>,
    b: View<'_>,
    s: &StereoSettings,
) -> Result<StereoReport, StereoError> {
    for v in [&a, &b] {
        let (w, h) = (v.lens.width, v.lens.height);
        let want = (3 * w * h) as usize;
        if v.frame.len() != want {
            return Err(StereoError::FrameSize {
                got: v.frame.len(),
                want,
                w,
                h,
            });
        }
    }
    let baseline = b.position - a.position;
    if baseline.length() < 1e-3 {
        return Err(StereoError::NoBaseline(baseline.length()));
    }
    let (la, lb) = (log_luminance(a.frame), log_luminance(b.frame));
    let (ca, cb) = (corners(&la, a.lens, s), corners(&lb, b.lens, s));
    let ray = |v: &View<'_>, p: DVec2| v.lens.unproject(p).map(|d| (v.to_scene * d).normalize());
    let ra: Vec<Option<DVec3>> = ca.iter().map(|c| ray(&a, c.at)).collect();
    let windows: Vec<Option<Vec<DVec3>>> = ca.iter().map(|c| window_rays(&a, c.at)).collect();
    let rb: Vec<Option<DVec3>> = cb.iter().map(|c| ray(&b, c.at)).collect();
    let min_parallax = s.min_parallax_deg.to_radians();
    let pixel_angle = |p: DVec2| {
        let (x, y) = (p.x as u32, p.y as u32);
        let (w, h) = (a.lens.width, a.lens.height);
        a.lens.pixel_solid_angle(x.min(w - 1), y.min(h - 1)).sqrt()
    };
    // Per pair on each other's epipolar curve: its correlation.
    let candidates = |i: usize| -> Vec<(usize, f64)> {
        let Some(da) = ra[i] else { return Vec::new() };
        rb.iter()
            .enumerate()
            .filter_map(|(j, db)| {
                let db = (*db)?;
                if da.angle_between(db) < min_parallax {
                    return None;
                }
                let (sa, tb) = closest_points(a.position, da, b.position, db)?;
                if sa <= 0.0 || tb <= 0.0 {
                    return None;
                }
                let (pa, pb) = (a.position + da * sa, b.position + db * tb);
                let rays = windows[i].as_deref()?;
                (pa.distance(pb) <= s.max_gap_px * pixel_angle(ca[i].at) * sa).then(|| {
                    let x = (pa + pb) / 2.0;
                    (
                        j,
                        ncc_through_plane((&a, &la, ca[i].at, rays), (&b, &lb), x),
                    )
                })
            })
            .collect()
    };
    let best_of = |c: &[(usize, f64)]| -> Option<(usize, f64, f64)> {
        let mut sorted = c.to_vec();
        sorted.sort_by(|x, y| y.1.total_cmp(&x.1));
        let first = *sorted.first()?;
        let second = sorted.get(1).map_or(-1.0, |x| x.1);
        Some((first.0, first.1, second))
    };
    let per_a: Vec<Vec<(usize, f64)>> = (0..ca.len()).map(candidates).collect();
    // B's candidates, for the mutual check: every A corner that listed it.
    let mut per_b: Vec<Vec<(usize, f64)>> = vec![Vec::new(); cb.len()];
    for (i, c) in per_a.iter().enumerate() {
        for &(j, v) in c {
            per_b[j].push((i, v));
        }
    }
    let (mut points, mut unmatched) = (Vec::new(), 0);
    let (mut ambiguous_n, mut not_mutual, mut uncertain) = (0, 0, 0);
    for (i, c) in per_a.iter().enumerate() {
        let Some((j, v, second)) = best_of(c) else {
            unmatched += 1;
            continue;
        };
        if v < s.min_ncc {
            unmatched += 1;
            continue;
        }
        let ambiguous = second > -1.0 && (1.0 - v) > s.ratio * (1.0 - second);
        let mutual = best_of(&per_b[j]).is_some_and(|(k, _, _)| k == i);
        let (Some(da), Some(db)) = (ra[i], rb[j]) else {
            continue;
        };
        let Some((sa, tb)) = closest_points(a.position, da, b.position, db) else {
            continue;
        };
        let (pa, pb) = (a.position + da * sa, b.position + db * tb);
        let position = (pa + pb) / 2.0;
        let r = position.distance(a.position);
        let gamma = da.angle_between(baseline.normalize());
        let sigma = r * r * pixel_angle(ca[i].at) / (baseline.length() * gamma.sin().max(1e-6));
        if ambiguous {
            ambiguous_n += 1;
            continue;
        }
        if !mutual {
            not_mutual += 1;
            continue;
        }
        if sigma > s.max_sigma * r {
            uncertain += 1;
            continue;
        }
        points.push(RoomPoint {
            position,
            in_a: ca[i].at,
            gap: pa.distance(pb),
            sigma,
            ncc: v,
        });
    }
    let (points, inconsistent) = consistent(points, a.position, s.max_depth_ratio);
    Ok(StereoReport {
        corners: [ca.len(), cb.len()],
        points,
        unmatched,
        ambiguous: ambiguous_n,
        not_mutual,
        uncertain,
        inconsistent,
    })
}

/// `points` without those whose distance from `a` is within `ratio` (either way) of fewer than
/// [`SUPPORT`] of their [`NEIGHBOURS`] nearest in view A's image, and how many went. With fewer
/// than four points all stay: there is nothing to judge them by.
fn consistent(points: Vec<RoomPoint>, a: DVec3, ratio: f64) -> (Vec<RoomPoint>, usize) {
    if points.len() < 4 {
        return (points, 0);
    }
    let depth: Vec<f64> = points.iter().map(|p| p.position.distance(a)).collect();
    let keep: Vec<bool> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut by: Vec<(f64, f64)> = points
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(j, q)| (q.in_a.distance_squared(p.in_a), depth[j]))
                .collect();
            by.sort_by(|x, y| x.0.total_cmp(&y.0));
            let support = by
                .iter()
                .take(NEIGHBOURS)
                .filter(|&&(_, d)| depth[i] <= ratio * d && d <= ratio * depth[i])
                .count();
            support >= SUPPORT
        })
        .collect();
    let refused = keep.iter().filter(|&&k| !k).count();
    let kept = points
        .into_iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(p))
        .collect();
    (kept, refused)
}

/// The mesh over `points` (from [`room_points`], view A at `a`): their Delaunay triangulation in
/// view A's image, each triangle lifted to 3D, those across a depth step or too long left out
/// (the [module docs](self)). Radiance zero: the map measures it.
pub fn mesh_from_points(points: &[RoomPoint], a: DVec3, s: &StereoSettings) -> Vec<Patch> {
    let at: Vec<delaunator::Point> = points
        .iter()
        .map(|p| delaunator::Point {
            x: p.in_a.x,
            y: p.in_a.y,
        })
        .collect();
    let t = delaunator::triangulate(&at);
    t.triangles
        .chunks_exact(3)
        .filter_map(|tri| {
            let c = [tri[0], tri[1], tri[2]].map(|k| points[k].position);
            let depth = c.map(|p| p.distance(a));
            let (lo, hi) = (
                depth.iter().copied().fold(f64::INFINITY, f64::min),
                depth.iter().copied().fold(0.0, f64::max),
            );
            let edge = (0..3)
                .map(|k| c[k].distance(c[(k + 1) % 3]))
                .fold(0.0, f64::max);
            let patch = Patch::new(c[0], c[1], c[2], DVec3::ZERO);
            (hi <= s.max_depth_ratio * lo && edge <= s.max_edge_m && patch.area() > 1e-8)
                .then_some(patch)
        })
        .collect()
}
