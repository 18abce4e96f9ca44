//! The detected corners ordered into the board's lattice, grown from seeds and checked square by
//! square (after libcbdetect's growing of a chessboard from seed corners, Geiger et al., ICRA 2012,
//! with OpenCV's habit of taking a corner only where the squares around it are a checkerboard's).
//!
//! In undistorted normalized coordinates (each corner's ray through the pipeline's lens, `x/z`,
//! `y/z`) a flat board maps to the image by one homography, so a lattice follows from four
//! corners: a seed, its nearest neighbour, the neighbour most across from that one, and the corner
//! that closes their quad. Their homography predicts the lattice points around the matched ones;
//! each is taken from the detections within a quarter of the local spacing or, where the saddle
//! response left it out (a hand's shadow, low contrast, blur), found by refining from the
//! prediction ([`super::corners::refine_at`]). A point joins only if the four squares around it
//! read as the checkerboard says: the two its parity calls dark both darker than the two it calls
//! light, by a contrast within a few times the seed quad's ([`CONTRAST_SPREAD`]), each square read
//! near the point ([`SQUARE_READ_AT`]). Clutter corners that happen to sit on a predicted point fail that test,
//! and so does every point past the board's edge (its outer squares border the white margin), so
//! a lattice stops at the board. The homography is refitted (DLT, Hartley-normalized) after every
//! ring, until the lattice stops growing.
//!
//! Seeds are tried strongest first, each detection at most once in any lattice, so every
//! checkerboard in view grows its own. A lattice of the board's `(cols − 1) × (rows − 1)` inner
//! corners (either way round), every one found, is the board; where several are, the largest in
//! the image is taken and the others are named in [`BoardCorners::notes`]; a lattice of another
//! count is never taken for the board. Of its four turns and flips, the two mirror images put the
//! camera under the board and are dropped, and of the two turns the board's colours choose: the
//! square at the lowest `x` and `y` is black (the other turn, by 180°, reads every colour
//! inverted).

use super::board::Board;
use super::corners::{Gray, SMOOTHING, refine_at};
use super::homography::{apply, fit_homography, start_from_homography};
use crate::lens::Lens;
use glam::{DMat3, DVec2, DVec3};

/// A point joins a lattice when its two dark squares are both below a fraction of its two light
/// squares' dimmer one (linear luminance, read near the point; [`Lattice::contrast`]): at most
/// this, whatever the board.
pub const CONTRAST: f64 = 0.8;

/// ... and at most this many times the seed quad's own contrast (its corners' worst): the print's
/// ink is one ink, and a lit board's dark squares stay within a few times each other over light
/// that varies across it. Measured on OpenCV's photos (read at the squares' centres): inner corners
/// 0.006–0.012, the points one row past the board's edge (its margin and the clipboard beyond)
/// 0.45–0.73.
pub const CONTRAST_SPREAD: f64 = 4.0;

/// ... but a limit of at least this, for a board whose seed reads nearly perfect black on white.
pub const MIN_CONTRAST_LIMIT: f64 = 0.2;

/// Seeds tried at most (strongest detections first, each at most once in any lattice).
const MAX_SEEDS: usize = 200;

/// A lattice no longer grows past this many points a side.
const MAX_SIDE: i32 = 70;

/// Other lattices are named in the notes from this many points (3 × 4) up: smaller ones are the
/// clutter's chance quads.
const NOTE_POINTS: usize = 12;

/// The board's inner corners as found: pixel positions and board-frame positions, pairwise.
#[derive(Debug, Clone)]
pub struct BoardCorners {
    /// Pixel positions (the centre of pixel `x` at `x + 0.5`).
    pub image: Vec<DVec2>,
    /// Board-frame positions, metres (`z = 0`).
    pub board: Vec<DVec2>,
    /// The homography from board metres to normalized image coordinates.
    pub homography: DMat3,
    /// What a user should know about how it was found (other boards in view).
    pub notes: Vec<String>,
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

/// Order `corners` (pixels, strongest first) into `board`'s lattice seen through `lens`, checked
/// and oriented on `gray` (the frame's luminance).
///
/// # Errors
/// [`LatticeError`]: too few corners, a lattice of another extent, or colours that do not read.
pub fn order_corners(
    corners: &[DVec2],
    lens: &Lens,
    board: &Board,
    gray: &Gray,
) -> Result<BoardCorners, LatticeError> {
    order_smoothed(corners, lens, board, gray, gray.smoothed(SMOOTHING))
}

/// [`order_corners`] with `gray` already smoothed by [`SMOOTHING`] (`smooth`), as the corners were
/// found on it.
///
/// # Errors
/// As [`order_corners`].
pub fn order_smoothed(
    corners: &[DVec2],
    lens: &Lens,
    board: &Board,
    gray: &Gray,
    smooth: Gray,
) -> Result<BoardCorners, LatticeError> {
    let (ic, ir) = board.inner();
    let expected = (ic * ir) as usize;
    let frame = Frame { lens, gray, smooth };
    let dets: Vec<(DVec2, DVec2)> = corners
        .iter()
        .filter_map(|&px| normalized(lens, px).map(|n| (px, n)))
        .collect();
    if dets.len() < 4 {
        return Err(LatticeError::TooFew {
            found: dets.len(),
            expected,
        });
    }
    let n: Vec<DVec2> = dets.iter().map(|d| d.1).collect();
    // Every lattice in view, each detection in at most one.
    let mut taken = vec![false; n.len()];
    let mut lattices: Vec<Lattice> = Vec::new();
    for seed in 0..n.len().min(MAX_SEEDS) {
        if taken[seed] {
            continue;
        }
        let Some(l) = grow(&frame, &dets, &taken, seed) else {
            continue;
        };
        for p in &l.points {
            if let Some(k) = p.detection {
                taken[k] = true;
            }
        }
        lattices.push(l);
    }
    let fits = |l: &Lattice| {
        let (gc, gr) = l.size();
        ((gc, gr) == (ic, ir) || (gc, gr) == (ir, ic)) && l.points.len() == expected
    };
    // Of the lattices with the board's count, the largest in the image; the rest are noted.
    let chosen = lattices
        .iter()
        .enumerate()
        .filter(|(_, l)| fits(l))
        .max_by(|a, b| a.1.area().total_cmp(&b.1.area()))
        .map(|(k, _)| k);
    let Some(chosen) = chosen else {
        let Some(best) = lattices.iter().max_by_key(|l| l.points.len()) else {
            return Err(LatticeError::TooFew {
                found: n.len(),
                expected,
            });
        };
        let (gc, gr) = best.size();
        // The board's shape with holes: corners the squares' test or the refinement lost.
        if (gc, gr) == (ic, ir) || (gc, gr) == (ir, ic) {
            return Err(LatticeError::TooFew {
                found: best.points.len(),
                expected,
            });
        }
        return Err(LatticeError::WrongExtent {
            got_cols: gc,
            got_rows: gr,
            cols: board.cols,
            rows: board.rows,
            inner_cols: ic,
            inner_rows: ir,
        });
    };
    let mut notes = Vec::new();
    let others: Vec<String> = lattices
        .iter()
        .enumerate()
        .filter(|(k, l)| *k != chosen && l.points.len() >= NOTE_POINTS)
        .map(|(_, l)| {
            let (gc, gr) = l.size();
            let kind = if fits(l) {
                "the board's count too, smaller in view"
            } else {
                "another count"
            };
            format!("{gc}x{gr} ({kind})")
        })
        .collect();
    let l = &lattices[chosen];
    let (gc, gr) = l.size();
    let rivals = lattices.iter().filter(|l| fits(l)).count() - 1;
    if !others.is_empty() {
        let took = if rivals > 0 {
            format!(
                "took the largest in view of the {} with the board's {ic}x{ir} inner corners",
                rivals + 1
            )
        } else {
            format!("took the {gc}x{gr} one, the board's count")
        };
        notes.push(format!(
            "{} other checkerboard lattice(s) in view: {}; {took}",
            others.len(),
            others.join(", ")
        ));
    }
    orient(l, board, &frame, notes)
}

/// The board's labelling of the lattice `l` (of the board's extent): of its turns and flips, the
/// one with the camera above the board whose colours agree.
fn orient(
    l: &Lattice,
    board: &Board,
    frame: &Frame<'_>,
    notes: Vec<String>,
) -> Result<BoardCorners, LatticeError> {
    let (ic, ir) = board.inner();
    let (i0, _, j0, _) = l.extent();
    let transposed = l.size() != (ic, ir);
    // Lattice index → board inner-corner index, for each turn and flip that fits the extent.
    let to_board = |p: &Point, flip_i: bool, flip_j: bool| -> (u32, u32) {
        let (a, b) = ((p.i - i0) as u32, (p.j - j0) as u32);
        let (a, b) = if transposed { (b, a) } else { (a, b) };
        (
            if flip_i { ic - 1 - a } else { a },
            if flip_j { ir - 1 - b } else { b },
        )
    };
    let mut candidates = Vec::new();
    for flip_i in [false, true] {
        for flip_j in [false, true] {
            let pairs: Vec<(DVec2, DVec2)> = l
                .points
                .iter()
                .map(|p| {
                    let (i, j) = to_board(p, flip_i, flip_j);
                    (DVec2::from(board.corner(i, j)), p.norm)
                })
                .collect();
            let Some(h) = fit_homography(&pairs) else {
                continue;
            };
            // A mirrored labelling reads the same colours along a board of odd length, but puts
            // the camera under the board: only labellings with the camera above it count.
            if !camera_above(&h) {
                continue;
            }
            let agree = colour_agreement(board, &h, frame.lens, frame.gray);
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
    for p in &l.points {
        let (i, j) = to_board(p, flip_i, flip_j);
        image.push(p.px);
        boardpts.push(DVec2::from(board.corner(i, j)));
    }
    Ok(BoardCorners {
        image,
        board: boardpts,
        homography: h,
        notes,
    })
}

/// The frame a lattice grows in.
struct Frame<'a> {
    lens: &'a Lens,
    /// Luminance, for the squares' test.
    gray: &'a Gray,
    /// Smoothed by [`SMOOTHING`], for refining corners.
    smooth: Gray,
}

/// One lattice point found: its lattice index, pixel and normalized positions, and the detection
/// it came from (`None`: refined from the prediction).
#[derive(Debug, Clone, Copy)]
struct Point {
    i: i32,
    j: i32,
    px: DVec2,
    norm: DVec2,
    detection: Option<usize>,
}

/// A grown lattice: its points, the homography from lattice indices to normalized coordinates,
/// and whether the square with its lowest corner at index `(0, 0)` is the dark one.
struct Lattice {
    points: Vec<Point>,
    h: DMat3,
    dark0: bool,
    /// The seed quad's worst [`Lattice::contrast`].
    seed_contrast: f64,
}

impl Lattice {
    /// `(i_min, i_max, j_min, j_max)`.
    fn extent(&self) -> (i32, i32, i32, i32) {
        self.points
            .iter()
            .fold((i32::MAX, i32::MIN, i32::MAX, i32::MIN), |a, p| {
                (a.0.min(p.i), a.1.max(p.i), a.2.min(p.j), a.3.max(p.j))
            })
    }

    /// Points along `i` and `j`.
    fn size(&self) -> (u32, u32) {
        let (i0, i1, j0, j1) = self.extent();
        ((i1 - i0 + 1) as u32, (j1 - j0 + 1) as u32)
    }

    /// Its area in the image, square pixels (the quad of its extent's corners, shoelace).
    fn area(&self) -> f64 {
        let (i0, i1, j0, j1) = self.extent();
        let at = |i: i32, j: i32| {
            self.points
                .iter()
                .find(|p| (p.i, p.j) == (i, j))
                .map_or(DVec2::ZERO, |p| p.px)
        };
        let q = [at(i0, j0), at(i1, j0), at(i1, j1), at(i0, j1)];
        0.5 * (0..4)
            .map(|k| q[k].perp_dot(q[(k + 1) % 4]))
            .sum::<f64>()
            .abs()
    }

    fn fit(&self) -> Option<DMat3> {
        fit_homography(
            &self
                .points
                .iter()
                .map(|p| (DVec2::new(f64::from(p.i), f64::from(p.j)), p.norm))
                .collect::<Vec<_>>(),
        )
    }

    /// Where lattice point `(i, j)` should be: its normalized position, a quarter of the local
    /// spacing there (the distance a match may be off), and the spacing in pixels.
    fn predict(&self, frame: &Frame<'_>, i: i32, j: i32) -> Option<(DVec2, f64, f64)> {
        let at = |x: i32, y: i32| apply(&self.h, DVec2::new(f64::from(x), f64::from(y)));
        let px = |q: DVec2| frame.lens.project(DVec3::new(q.x, q.y, 1.0));
        let (p, pi, pj) = (at(i, j), at(i + 1, j), at(i, j + 1));
        let spacing = (pi - p).length().min((pj - p).length());
        let (c, ci, cj) = (px(p)?, px(pi)?, px(pj)?);
        Some((p, 0.25 * spacing, (ci - c).length().min((cj - c).length())))
    }

    /// Drop the rows and columns at the lattice's edges that hold fewer than half their length
    /// (a point or two the squares' test let past the board's edge), until none does.
    fn prune_edges(&mut self) {
        loop {
            let (i0, i1, j0, j1) = self.extent();
            let (along_i, along_j) = ((j1 - j0 + 1) as usize, (i1 - i0 + 1) as usize);
            // An edge: the index it fixes (`i` or `j`), its value, and its length.
            let edges = [
                (true, i0, along_i),
                (true, i1, along_i),
                (false, j0, along_j),
                (false, j1, along_j),
            ];
            let on = |p: &Point, fixes_i: bool, v: i32| if fixes_i { p.i == v } else { p.j == v };
            let sparse = edges.into_iter().find(|&(fixes_i, v, len)| {
                2 * self.points.iter().filter(|p| on(p, fixes_i, v)).count() < len
            });
            match sparse {
                Some((fixes_i, v, _)) if self.points.len() > 4 => {
                    self.points.retain(|p| !on(p, fixes_i, v));
                }
                _ => return,
            }
        }
    }

    /// Refine every point with the window and ring its squares' size calls for (a detection was
    /// refined with the small ones), keeping a point where that fails or strays.
    fn polish(&mut self, frame: &Frame<'_>) {
        for k in 0..self.points.len() {
            let p = self.points[k];
            let Some((q, tolerance, spacing_px)) = self.predict(frame, p.i, p.j) else {
                continue;
            };
            let Some(px) = refine_at(&frame.smooth, p.px, spacing_px) else {
                continue;
            };
            if let Some(norm) = normalized(frame.lens, px)
                && (norm - q).length() < tolerance
            {
                self.points[k].px = px;
                self.points[k].norm = norm;
            }
        }
    }

    /// Whether the square whose lowest corner is lattice index `(a, b)` is dark.
    fn dark(&self, a: i32, b: i32) -> bool {
        self.dark0 ^ ((a + b).rem_euclid(2) == 1)
    }

    /// Whether the four squares around lattice point `(i, j)` read as the checkerboard says:
    /// their [`Lattice::contrast`] within [`CONTRAST_SPREAD`] times the seed's, clamped to
    /// [`MIN_CONTRAST_LIMIT`]`..=`[`CONTRAST`].
    fn squares_agree(&self, frame: &Frame<'_>, i: i32, j: i32) -> bool {
        let limit = (CONTRAST_SPREAD * self.seed_contrast).clamp(MIN_CONTRAST_LIMIT, CONTRAST);
        self.contrast(frame, i, j).is_some_and(|c| c < limit)
    }

    /// The brighter of the two squares around lattice point `(i, j)` that its parity calls dark,
    /// over the dimmer of the two it calls light: about 0.01 at a printed board's inner corner,
    /// above 1 where the parity is wrong. `None` where a square is off the frame.
    fn contrast(&self, frame: &Frame<'_>, i: i32, j: i32) -> Option<f64> {
        let (mut dark, mut light) = (f64::MIN, f64::MAX);
        for (a, b) in [(i - 1, j - 1), (i, j - 1), (i - 1, j), (i, j)] {
            let v = square_luminance(frame, &self.h, (i, j), (a, b))?;
            if self.dark(a, b) {
                dark = dark.max(v);
            } else {
                light = light.min(v);
            }
        }
        Some(dark / light.max(f64::MIN_POSITIVE))
    }
}

/// Where a point's squares are read: this far from the point towards each square's centre, in
/// lattice units (the centre is 0.5 away diagonally). Near the corner, a board's outer squares
/// are read on the board even where its print cuts them narrower than the rest (OpenCV's sample
/// board's first column is half a square wide).
pub const SQUARE_READ_AT: f64 = 0.3;

/// The mean luminance of the part of square `(a, b)` (its lowest corner at that lattice index)
/// next to its corner at lattice point `p`: five samples about [`SQUARE_READ_AT`] from `p`,
/// through `h` (lattice → normalized) and the lens. `None` off the frame.
fn square_luminance(
    frame: &Frame<'_>,
    h: &DMat3,
    p: (i32, i32),
    square: (i32, i32),
) -> Option<f64> {
    let toward = |corner: i32, lowest: i32| if lowest == corner { 1.0 } else { -1.0 };
    let c = DVec2::new(
        f64::from(p.0) + SQUARE_READ_AT * toward(p.0, square.0),
        f64::from(p.1) + SQUARE_READ_AT * toward(p.1, square.1),
    );
    let mut sum = 0.0;
    for d in [
        DVec2::ZERO,
        DVec2::new(0.08, 0.0),
        DVec2::new(-0.08, 0.0),
        DVec2::new(0.0, 0.08),
        DVec2::new(0.0, -0.08),
    ] {
        let q = apply(h, c + d);
        let px = frame.lens.project(DVec3::new(q.x, q.y, 1.0))?;
        let inside = px.x >= 0.0
            && px.y >= 0.0
            && px.x < frame.gray.width as f64
            && px.y < frame.gray.height as f64;
        if !inside {
            return None;
        }
        sum += frame.gray.sample(px);
    }
    Some(sum / 5.0)
}

/// The lattice grown from detection `seed` (of `dets`, pixel and normalized positions, those in
/// `taken` belonging to another lattice), or `None` if its seed quad is not a checkerboard's.
fn grow(
    frame: &Frame<'_>,
    dets: &[(DVec2, DVec2)],
    taken: &[bool],
    seed: usize,
) -> Option<Lattice> {
    let n: Vec<DVec2> = dets.iter().map(|d| d.1).collect();
    let s = n[seed];
    let mut near: Vec<usize> = (0..n.len()).filter(|&k| k != seed && !taken[k]).collect();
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
        .filter(|&k| !taken[k])
        .min_by(|&x, &y| (n[x] - guess).length().total_cmp(&(n[y] - guess).length()))?;
    if (n[d] - guess).length() > 0.35 * u.length().min(v.length()) {
        return None;
    }
    let point = |i, j, k: usize| Point {
        i,
        j,
        px: dets[k].0,
        norm: dets[k].1,
        detection: Some(k),
    };
    let mut l = Lattice {
        points: vec![
            point(0, 0, seed),
            point(1, 0, a),
            point(0, 1, b),
            point(1, 1, d),
        ],
        h: DMat3::IDENTITY,
        dark0: false,
        seed_contrast: CONTRAST,
    };
    l.h = l.fit()?;
    // The seed quad's square decides the parity; all four corners must then agree with it.
    let inside = square_luminance(frame, &l.h, (0, 0), (0, 0))?;
    let around = [(-1, -1), (0, -1), (-1, 0)]
        .iter()
        .map(|&s| square_luminance(frame, &l.h, (0, 0), s))
        .sum::<Option<f64>>()?
        / 3.0;
    l.dark0 = inside < around;
    let mut worst: f64 = 0.0;
    for p in &l.points {
        worst = worst.max(l.contrast(frame, p.i, p.j)?);
    }
    if worst >= CONTRAST {
        return None;
    }
    l.seed_contrast = worst;
    let mut used: Vec<bool> = taken.to_vec();
    for k in l.points.iter().filter_map(|p| p.detection) {
        used[k] = true;
    }
    loop {
        let (i0, i1, j0, j1) = l.extent();
        if i1 - i0 >= MAX_SIDE || j1 - j0 >= MAX_SIDE {
            break;
        }
        let before = l.points.len();
        for i in i0 - 1..=i1 + 1 {
            for j in j0 - 1..=j1 + 1 {
                if l.points.iter().any(|p| (p.i, p.j) == (i, j)) {
                    continue;
                }
                if let Some(p) = find_point(frame, &l, dets, &used, i, j) {
                    if let Some(k) = p.detection {
                        used[k] = true;
                    }
                    l.points.push(p);
                }
            }
        }
        if l.points.len() == before {
            break;
        }
        l.h = l.fit()?;
    }
    l.prune_edges();
    l.h = l.fit()?;
    l.polish(frame);
    l.h = l.fit()?;
    Some(l)
}

/// Lattice point `(i, j)` of `l`: the nearest free detection within a quarter of the local
/// spacing of where `l` predicts it, else the x-junction refined from the prediction; taken if
/// the squares around it agree.
fn find_point(
    frame: &Frame<'_>,
    l: &Lattice,
    dets: &[(DVec2, DVec2)],
    used: &[bool],
    i: i32,
    j: i32,
) -> Option<Point> {
    let (p, tolerance, spacing_px) = l.predict(frame, i, j)?;
    let nearest = (0..dets.len()).filter(|&k| !used[k]).min_by(|&x, &y| {
        (dets[x].1 - p)
            .length()
            .total_cmp(&(dets[y].1 - p).length())
    });
    let found = match nearest {
        Some(k) if (dets[k].1 - p).length() < tolerance => Point {
            i,
            j,
            px: dets[k].0,
            norm: dets[k].1,
            detection: Some(k),
        },
        _ => {
            let predicted = frame.lens.project(DVec3::new(p.x, p.y, 1.0))?;
            let px = refine_at(&frame.smooth, predicted, spacing_px)?;
            let norm = normalized(frame.lens, px)?;
            if (norm - p).length() >= tolerance {
                return None;
            }
            Point {
                i,
                j,
                px,
                norm,
                detection: None,
            }
        }
    };
    l.squares_agree(frame, i, j).then_some(found)
}

/// Whether the pose the homography `h` (board metres → normalized) starts from has the camera
/// above the board (`z > 0` in its frame), as it is above the ground.
fn camera_above(h: &DMat3) -> bool {
    let (r, t) = start_from_homography(h);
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
