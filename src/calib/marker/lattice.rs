//! The detected corners ordered into the board's lattice.
//!
//! In undistorted normalized coordinates (each corner's ray through the pipeline's lens, `x/z`,
//! `y/z`) the ground plane maps to the image by one homography, so the whole lattice follows from
//! four corners: a seed (the strongest corners first, then those nearest the detections'
//! centroid), its nearest neighbour, the
//! neighbour most across from that one, and the corner that closes their quad. Their homography
//! predicts every lattice point; the detections within a quarter of the local spacing are
//! matched, the homography refitted to all matches (DLT, Hartley-normalized), and again until the
//! matches stop growing. The matched extent must be the board's `(cols − 1) × (rows − 1)` inner
//! corners (either way round); of its four turns and flips, the two mirror images put the camera
//! under the ground and are dropped, and of the two turns the board's colours choose: the square
//! at the lowest `x` and `y` is black (the other turn, by 180°, reads every colour inverted).

use super::Board;
use super::corners::Gray;
use crate::lens::Lens;
use glam::{DMat3, DVec2, DVec3};

/// The board's inner corners as found: pixel positions and board-frame positions, pairwise.
#[derive(Debug, Clone)]
pub struct BoardCorners {
    /// Pixel positions (the centre of pixel `x` at `x + 0.5`).
    pub image: Vec<DVec2>,
    /// Board-frame positions, metres (`z = 0`).
    pub board: Vec<DVec2>,
    /// The homography from board metres to normalized image coordinates.
    pub homography: DMat3,
}

/// Why no board was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LatticeError {
    /// Too few x-junctions.
    #[error(
        "found {found} checkerboard corners, fewer than the board's {expected} inner corners: is \
         the board in view, flat, lit and in focus?"
    )]
    TooFew {
        /// Corners found.
        found: usize,
        /// The board's inner corners.
        expected: usize,
    },
    /// A lattice, but not the board's.
    #[error(
        "the corners make a {got_cols}x{got_rows} lattice, but a {cols}x{rows}-square board has \
         {inner_cols}x{inner_rows} inner corners: is the whole board in view, and --marker right?"
    )]
    WrongExtent {
        /// Lattice size found.
        got_cols: u32,
        /// Lattice size found.
        got_rows: u32,
        /// The board's squares.
        cols: u32,
        /// The board's squares.
        rows: u32,
        /// Its inner corners.
        inner_cols: u32,
        /// Its inner corners.
        inner_rows: u32,
    },
    /// The colours do not say which way the board lies.
    #[error(
        "the board's squares do not read as a checkerboard ({agree:.0} % of them agree with any \
         orientation): is it lit evenly?"
    )]
    Colours {
        /// Best agreement, percent.
        agree: f64,
    },
}

fn normalized(lens: &Lens, px: DVec2) -> Option<DVec2> {
    let d = lens.unproject(px)?;
    (d.z > 1e-9).then(|| DVec2::new(d.x / d.z, d.y / d.z))
}

fn apply(h: &DMat3, p: DVec2) -> DVec2 {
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

/// Order `corners` (pixels) into `board`'s lattice seen through `lens`, its orientation read from
/// `gray` (the frame's luminance).
///
/// # Errors
/// [`LatticeError`]: too few corners, a lattice of another extent, or colours that do not read.
pub fn order_corners(
    corners: &[DVec2],
    lens: &Lens,
    board: &Board,
    gray: &Gray,
) -> Result<BoardCorners, LatticeError> {
    let (ic, ir) = board.inner();
    let expected = (ic * ir) as usize;
    let pts: Vec<(DVec2, DVec2)> = corners
        .iter()
        .filter_map(|&px| normalized(lens, px).map(|n| (px, n)))
        .collect();
    if pts.len() < expected {
        return Err(LatticeError::TooFew {
            found: pts.len(),
            expected,
        });
    }
    let n: Vec<DVec2> = pts.iter().map(|p| p.1).collect();
    // Seeds, until one grows the board's lattice: the strongest corners (a printed board's black
    // and white outdo a floor's tiles; `corners` comes strongest first), then those nearest the
    // detections' centroid.
    let centroid = n.iter().copied().sum::<DVec2>() / n.len() as f64;
    let mut near: Vec<usize> = (0..n.len()).collect();
    near.sort_by(|&a, &b| {
        (n[a] - centroid)
            .length()
            .total_cmp(&(n[b] - centroid).length())
    });
    let mut order: Vec<usize> = (0..n.len().min(8)).collect();
    order.extend(near.into_iter().filter(|k| *k >= 8).take(8));
    let mut best: Option<Grown> = None;
    for &seed in &order {
        let Some((matches, h)) = grow(&n, seed) else {
            continue;
        };
        if best.as_ref().is_none_or(|b| matches.len() > b.0.len()) {
            let done = matches.len() >= expected;
            best = Some((matches, h));
            if done {
                break;
            }
        }
    }
    let Some((matches, _)) = best else {
        return Err(LatticeError::TooFew { found: 0, expected });
    };
    let (i0, i1, j0, j1) = extent(&matches);
    let (gc, gr) = ((i1 - i0 + 1) as u32, (j1 - j0 + 1) as u32);
    let transposed = match (gc, gr) {
        (c, r) if (c, r) == (ic, ir) => false,
        (c, r) if (c, r) == (ir, ic) => true,
        _ => {
            return Err(LatticeError::WrongExtent {
                got_cols: gc,
                got_rows: gr,
                cols: board.cols,
                rows: board.rows,
                inner_cols: ic,
                inner_rows: ir,
            });
        }
    };
    if matches.len() < expected {
        return Err(LatticeError::TooFew {
            found: matches.len(),
            expected,
        });
    }
    // Lattice index → board inner-corner index, for each turn and flip that fits the extent.
    let to_board = |m: &(i32, i32, usize), flip_i: bool, flip_j: bool| -> (u32, u32) {
        let (a, b) = ((m.0 - i0) as u32, (m.1 - j0) as u32);
        let (a, b) = if transposed { (b, a) } else { (a, b) };
        (
            if flip_i { ic - 1 - a } else { a },
            if flip_j { ir - 1 - b } else { b },
        )
    };
    let mut candidates = Vec::new();
    for flip_i in [false, true] {
        for flip_j in [false, true] {
            let pairs: Vec<(DVec2, DVec2)> = matches
                .iter()
                .map(|m| {
                    let (i, j) = to_board(m, flip_i, flip_j);
                    (DVec2::from(board.corner(i, j)), n[m.2])
                })
                .collect();
            let Some(h) = fit_homography(&pairs) else {
                continue;
            };
            // A mirrored labelling reads the same colours along a board of odd length, but puts
            // the camera under the ground: only labellings with the camera above it count.
            if !camera_above(&h) {
                continue;
            }
            let agree = colour_agreement(board, &h, lens, gray);
            candidates.push((agree, flip_i, flip_j, h));
        }
    }
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
    let Some(&(agree, flip_i, flip_j, h)) = candidates.first() else {
        return Err(LatticeError::Colours { agree: 0.0 });
    };
    if agree < 0.9 {
        return Err(LatticeError::Colours {
            agree: 100.0 * agree,
        });
    }
    let (mut image, mut boardpts) = (Vec::new(), Vec::new());
    for m in &matches {
        let (i, j) = to_board(m, flip_i, flip_j);
        image.push(pts[m.2].0);
        boardpts.push(DVec2::from(board.corner(i, j)));
    }
    Ok(BoardCorners {
        image,
        board: boardpts,
        homography: h,
    })
}

/// A grown lattice: matches `(i, j, detection)` and the homography (lattice → normalized).
type Grown = (Vec<(i32, i32, usize)>, DMat3);

/// The lattice indices' extent of `matches`: `(i_min, i_max, j_min, j_max)`.
fn extent(matches: &[(i32, i32, usize)]) -> (i32, i32, i32, i32) {
    matches
        .iter()
        .fold((i32::MAX, i32::MIN, i32::MAX, i32::MIN), |a, m| {
            (a.0.min(m.0), a.1.max(m.0), a.2.min(m.1), a.3.max(m.1))
        })
}

/// The homography from lattice indices to the matched detections `n`.
fn fit_lattice(matches: &[(i32, i32, usize)], n: &[DVec2]) -> Option<DMat3> {
    fit_homography(
        &matches
            .iter()
            .map(|m| (DVec2::new(f64::from(m.0), f64::from(m.1)), n[m.2]))
            .collect::<Vec<_>>(),
    )
}

/// Matches `(i, j, detection)` of the lattice grown from `seed`, and its homography (lattice →
/// normalized).
fn grow(n: &[DVec2], seed: usize) -> Option<Grown> {
    let s = n[seed];
    let mut near: Vec<usize> = (0..n.len()).filter(|&k| k != seed).collect();
    near.sort_by(|&a, &b| (n[a] - s).length().total_cmp(&(n[b] - s).length()));
    near.truncate(8);
    let a = *near.first()?;
    let u = n[a] - s;
    // The neighbour most across from u, of a similar spacing.
    let b = near
        .iter()
        .copied()
        .filter(|&k| k != a)
        .filter(|&k| {
            let l = (n[k] - s).length();
            l < 2.0 * u.length() && l > 0.5 * u.length()
        })
        .max_by(|&x, &y| {
            let c = |k: usize| (u.perp_dot(n[k] - s) / (u.length() * (n[k] - s).length())).abs();
            c(x).total_cmp(&c(y))
        })?;
    let v = n[b] - s;
    if (u.perp_dot(v) / (u.length() * v.length())).abs() < 0.5 {
        return None;
    }
    let guess = s + u + v;
    let d = (0..n.len())
        .min_by(|&x, &y| (n[x] - guess).length().total_cmp(&(n[y] - guess).length()))?;
    if (n[d] - guess).length() > 0.35 * u.length().min(v.length()) {
        return None;
    }
    let mut matches = vec![(0, 0, seed), (1, 0, a), (0, 1, b), (1, 1, d)];
    let mut h = fit_lattice(&matches, n)?;
    for _ in 0..40 {
        let mut next: Vec<(i32, i32, usize)> = Vec::new();
        let mut used = vec![false; n.len()];
        // Search the lattice around the matched extent, one ring further each round.
        let (i0, i1, j0, j1) = extent(&matches);
        for i in i0 - 1..=i1 + 1 {
            for j in j0 - 1..=j1 + 1 {
                let p = apply(&h, DVec2::new(f64::from(i), f64::from(j)));
                let spacing = (apply(&h, DVec2::new(f64::from(i) + 1.0, f64::from(j))) - p)
                    .length()
                    .min((apply(&h, DVec2::new(f64::from(i), f64::from(j) + 1.0)) - p).length());
                let Some(k) = (0..n.len())
                    .filter(|&k| !used[k])
                    .min_by(|&x, &y| (n[x] - p).length().total_cmp(&(n[y] - p).length()))
                else {
                    continue;
                };
                if (n[k] - p).length() < 0.25 * spacing {
                    used[k] = true;
                    next.push((i, j, k));
                }
            }
        }
        let grew = next.len() > matches.len();
        if next.len() >= 4 {
            matches = next;
            h = fit_lattice(&matches, n)?;
        }
        if !grew {
            break;
        }
    }
    Some((matches, h))
}

/// Whether the pose the homography `h` (board metres → normalized) starts from has the camera
/// above the board (`z > 0` in its frame), as it is above the ground.
fn camera_above(h: &DMat3) -> bool {
    let (r, t) = super::pose::start_from_homography(h);
    (-(r.transpose() * t)).z > 0.0
}

/// The share of the board's squares whose luminance at their centre (through `h` and `lens`)
/// falls on the side of the median their colour says.
fn colour_agreement(board: &Board, h: &DMat3, lens: &Lens, gray: &Gray) -> f64 {
    let mut samples = Vec::new();
    for c in 0..board.cols {
        for r in 0..board.rows {
            let centre = DVec2::new(
                (f64::from(c) + 0.5 - 0.5 * f64::from(board.cols)) * board.square,
                (f64::from(r) + 0.5 - 0.5 * f64::from(board.rows)) * board.square,
            );
            let q = apply(h, centre);
            let Some(px) = lens.project(DVec3::new(q.x, q.y, 1.0)) else {
                continue;
            };
            let (x, y) = (px.x.floor() as i64, px.y.floor() as i64);
            if x < 0 || y < 0 || x >= gray.width as i64 || y >= gray.height as i64 {
                continue;
            }
            samples.push((
                gray.v[y as usize * gray.width + x as usize],
                board.is_black(c, r),
            ));
        }
    }
    if samples.is_empty() {
        return 0.0;
    }
    let mut v: Vec<f32> = samples.iter().map(|s| s.0).collect();
    v.sort_by(f32::total_cmp);
    let median = v[v.len() / 2];
    let agree = samples
        .iter()
        .filter(|(l, black)| (*l < median) == *black)
        .count();
    agree as f64 / (board.cols * board.rows) as f64
}
