//! Lamps located from two probe views (paper §2.1's stereo, for the sources that dominate a
//! room's light).
//!
//! A lamp seen from probe positions `A` and `B` along unit directions `d_A`, `d_B` (its
//! luminance centroid in each frame, [`crate::sun::SunDetector`]) lies near both rays. The points
//! of closest approach `A + s d_A`, `B + t d_B` solve
//!
//! ```text
//! [ 1      −d_A·d_B ] [s]   [ d_A·(B − A) ]
//! [ d_A·d_B   −1    ] [t] = [ d_B·(B − A) ]
//! ```
//!
//! and the lamp is their midpoint; the rays' distance there (the `gap`) is the pair's epipolar
//! inconsistency: a lamp of one view is matched to the lamp of the other with the smallest gap,
//! and a pair whose gap exceeds both lamps' own size is no match. The depth's error grows as the
//! baseline shrinks: a direction error `δ` moves the point by about `δ r² / b` along the view at
//! distance `r` with baseline `b`. One view has no depth: [`locate_lamps`] refuses it.

use crate::env::Sun;
use glam::DVec3;

/// A lamp located from two views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LampFix {
    /// Its centre, scene frame (m).
    pub position: DVec3,
    /// The two rays' distance at their closest approach (m): how well the views agree.
    pub gap: f64,
    /// Its size: the mean of the two views' angular radii times their distances (m).
    pub radius_m: f64,
    /// Its radiance (the first view's, camera units).
    pub radiance: DVec3,
    /// Which source of each view it is (indices into the views' lists).
    pub sources: [usize; 2],
}

/// Why lamps cannot be located.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocateError {
    /// Not two views.
    #[error(
        "locating near lamps needs two probe views from different positions, got {0}: one view \
         gives directions, not distances (move the probe between two marked spots, or use a \
         second probe; or keep the lamps on the dome as distant light)"
    )]
    Views(usize),
    /// The two positions coincide.
    #[error("the two probe positions are {0:.4} m apart: too close to give a distance")]
    Baseline(f64),
}

/// The parameters `(s, t)` of the closest points of the rays `a + s·da`, `b + t·db` (unit
/// directions); `None` for parallel rays.
pub fn closest_points(a: DVec3, da: DVec3, b: DVec3, db: DVec3) -> Option<(f64, f64)> {
    let w = b - a;
    let c = da.dot(db);
    let det = c * c - 1.0;
    if det.abs() < 1e-12 {
        return None;
    }
    let (p, q) = (da.dot(w), db.dot(w));
    // [1 −c; c −1][s t]ᵀ = [p q]ᵀ.
    let s = (-p + c * q) / det;
    let t = (-c * p + q) / det;
    Some((s, t))
}

/// The midpoint of the rays' closest points and their distance there, for rays that meet in
/// front of both origins.
pub fn triangulate(a: DVec3, da: DVec3, b: DVec3, db: DVec3) -> Option<(DVec3, f64)> {
    let (s, t) = closest_points(a, da, b, db)?;
    if s <= 0.0 || t <= 0.0 {
        return None;
    }
    let (pa, pb) = (a + da * s, b + db * t);
    Some(((pa + pb) / 2.0, pa.distance(pb)))
}

/// The lamps of two views — each the sources found in one probe frame and the probe's position
/// there — matched by the smallest gap and triangulated (see the [module docs](self)).
///
/// # Errors
/// [`LocateError`] for other than two views, or two positions less than a millimetre apart.
pub fn locate_lamps(views: &[(Vec<Sun>, DVec3)]) -> Result<Vec<LampFix>, LocateError> {
    let [(lamps_a, a), (lamps_b, b)] = views else {
        return Err(LocateError::Views(views.len()));
    };
    let baseline = a.distance(*b);
    if baseline < 1e-3 {
        return Err(LocateError::Baseline(baseline));
    }
    let mut out = Vec::new();
    let mut taken = vec![false; lamps_b.len()];
    for (i, la) in lamps_a.iter().enumerate() {
        let best = lamps_b
            .iter()
            .enumerate()
            .filter(|(j, _)| !taken[*j])
            .filter_map(|(j, lb)| {
                let (p, gap) = triangulate(*a, la.direction, *b, lb.direction)?;
                let size = la.radius * p.distance(*a) + lb.radius * p.distance(*b);
                (gap <= size).then_some((j, p, gap, size / 2.0))
            })
            .min_by(|x, y| x.2.total_cmp(&y.2));
        if let Some((j, position, gap, radius_m)) = best {
            taken[j] = true;
            out.push(LampFix {
                position,
                gap,
                radius_m,
                radiance: la.radiance,
                sources: [i, j],
            });
        }
    }
    Ok(out)
}
