//! AprilTag boards (`--marker apriltag:36h11[:COLSxROWS]`): markers that name themselves, so a
//! board is found from any of its tags in view, in clutter, with others of its family around, and
//! with parts of it hidden. Detection and decoding are `kornia-apriltag`'s (a port of the AprilTag
//! 3 library); the board's layout and the pose are ours.
//!
//! A board is Kalibr's AprilGrid: `cols × rows` tags of the 36h11 family, tag `id = row · cols +
//! col`, `col` along the board's `x`, `row` along its `y`, the gap between tags `spacing` times a
//! tag's side (Kalibr's 0.3). A tag's side is its black square's (8 of its 10 cells; the white
//! ring around it is part of the gap). `apriltag:36h11` alone is one tag. The board's frame is the
//! checkerboard's: origin at the board's centre, `z` up out of it, its printed image's top row the
//! highest `y` (a top-down view, `x` to the right).
//!
//! Each tag found gives its four corners; all the board's tags in view make one homography (DLT in
//! the lens's undistorted coordinates) and the pose is refined through the lens as a
//! checkerboard's is ([`super::pose::solve_pose`]).

use super::homography::fit_homography;
use super::lattice::BoardCorners;
use super::pose::{MarkerPose, solve_pose};
use crate::lens::Lens;
use glam::DVec2;
use kornia_apriltag::family::{TagFamily, TagFamilyKind};
use kornia_apriltag::{AprilTagDecoder, DecodeTagsConfig};

/// Kalibr's gap between tags, a fraction of a tag's side.
pub const KALIBR_SPACING: f64 = 0.3;

/// A tag's corners must be decoded with at most this many bit errors to count (36h11 corrects
/// up to 5; 1 keeps a false positive in clutter out).
pub const MAX_HAMMING: u8 = 1;

/// A tag corner's refinement window, as a share of a cell (pixels): the corner's neighbourhood
/// within the black square's border cell.
pub const REFINE_SHARE: f64 = 0.6;

/// An AprilGrid of 36h11 tags.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagBoard {
    /// Tags along `x`.
    pub cols: u32,
    /// Tags along `y`.
    pub rows: u32,
    /// A tag's side (its black square), metres.
    pub tag: f64,
    /// The gap between tags, a fraction of [`Self::tag`].
    pub spacing: f64,
}

/// The 36h11 family's layout (10 × 10 cells, the black square 8 × 8, 36 data bits) and codes.
fn family() -> Result<TagFamily, String> {
    TagFamily::try_from(&TagFamilyKind::Tag36H11).map_err(|e| format!("tag family 36h11: {e}"))
}

impl TagBoard {
    /// Parse `apriltag:36h11` (one tag) or `apriltag:36h11:COLSxROWS` with tags of `tag` metres.
    ///
    /// # Errors
    /// What is wrong with the text or the numbers.
    pub fn parse(marker: &str, tag: f64) -> Result<Self, String> {
        let rest = marker.strip_prefix("apriltag:").ok_or_else(|| {
            format!("--marker {marker:?}: expected apriltag:36h11 or apriltag:36h11:COLSxROWS")
        })?;
        let (family, dims) = rest.split_once(':').unwrap_or((rest, "1x1"));
        if family != "36h11" {
            return Err(format!(
                "--marker {marker:?}: the tag family {family:?} is not supported: use 36h11"
            ));
        }
        let (c, r) = dims
            .split_once('x')
            .ok_or_else(|| format!("--marker {marker:?}: expected COLSxROWS after 36h11:"))?;
        let count = |s: &str| -> Result<u32, String> {
            s.parse()
                .map_err(|_| format!("--marker {marker:?}: {s:?} is not a count of tags"))
        };
        let b = Self {
            cols: count(c)?,
            rows: count(r)?,
            tag,
            spacing: KALIBR_SPACING,
        };
        if !(1..=24).contains(&b.cols) || !(1..=24).contains(&b.rows) {
            return Err(format!(
                "--marker {marker:?}: {}x{} tags: each count must be in 1..=24 (587 tags in 36h11)",
                b.cols, b.rows
            ));
        }
        if !(tag.is_finite() && (0.001..=1.0).contains(&tag)) {
            return Err(format!(
                "--size {tag}: expected the side of a tag's black square in metres, 0.001 to 1"
            ));
        }
        Ok(b)
    }

    /// Distance between neighbouring tags' origins, metres.
    fn pitch(&self) -> f64 {
        self.tag * (1.0 + self.spacing)
    }

    /// The tags' extent, metres (from the first tag's outer corner to the last's).
    fn extent(&self) -> [f64; 2] {
        [
            f64::from(self.cols) * self.pitch() - self.spacing * self.tag,
            f64::from(self.rows) * self.pitch() - self.spacing * self.tag,
        ]
    }

    /// Tags on the board.
    pub fn tags(&self) -> u32 {
        self.cols * self.rows
    }

    /// Corners of tag `id` in the board's frame (metres, `z = 0`), in the tag's own order
    /// (top-left, top-right, bottom-right, bottom-left as printed); `None` off the board.
    pub fn corners(&self, id: u32) -> Option<[DVec2; 4]> {
        if id >= self.tags() {
            return None;
        }
        let (col, row) = (id % self.cols, id / self.cols);
        let [w, h] = self.extent();
        let x0 = f64::from(col) * self.pitch() - 0.5 * w;
        let y0 = f64::from(row) * self.pitch() - 0.5 * h;
        let s = self.tag;
        Some([
            DVec2::new(x0, y0 + s),
            DVec2::new(x0 + s, y0 + s),
            DVec2::new(x0 + s, y0),
            DVec2::new(x0, y0),
        ])
    }

    /// The margin around the tags in [`Self::image`], metres: half a tag.
    fn margin(&self) -> f64 {
        0.5 * self.tag
    }

    /// Width and height of [`Self::image`] in metres (the tags and their margin).
    pub fn image_size(&self) -> [f64; 2] {
        let [w, h] = self.extent();
        [w + 2.0 * self.margin(), h + 2.0 * self.margin()]
    }

    /// The board as an sRGB image for printing, `px` pixels a tag cell (a tag's black square is 8
    /// cells), white around; its top row is the board's highest `y`. Also the texture a test's
    /// scene lays on the ground.
    ///
    /// # Errors
    /// If the family's tables cannot be had (a bug of the crate).
    pub fn image(&self, px: u32) -> Result<image::RgbImage, String> {
        let f = family()?;
        let cell = self.tag / f.width_at_border as f64;
        let [w, h] = self.image_size();
        let (wp, hp) = (
            (w / cell * f64::from(px)).round() as u32,
            (h / cell * f64::from(px)).round() as u32,
        );
        let m = self.margin();
        let [ew, eh] = self.extent();
        Ok(image::RgbImage::from_fn(wp, hp, |x, y| {
            // The pixel's centre in the board's frame.
            let bx = (f64::from(x) + 0.5) / f64::from(wp) * w - m - 0.5 * ew;
            let by = 0.5 * eh + m - (f64::from(y) + 0.5) / f64::from(hp) * h;
            let black = self.is_black(&f, cell, bx + 0.5 * ew, by + 0.5 * eh);
            if black {
                image::Rgb([20, 20, 20])
            } else {
                image::Rgb([235, 235, 235])
            }
        }))
    }

    /// Whether the board is black at `(x, y)` metres from its first tag's outer (bottom-left)
    /// corner.
    fn is_black(&self, f: &TagFamily, cell: f64, x: f64, y: f64) -> bool {
        let p = self.pitch();
        if x < 0.0 || y < 0.0 {
            return false;
        }
        let (col, row) = ((x / p).floor(), (y / p).floor());
        if col >= f64::from(self.cols) || row >= f64::from(self.rows) {
            return false;
        }
        let (u, v) = (x - col * p, y - row * p);
        if u >= self.tag || v >= self.tag {
            return false;
        }
        let id = row as u32 * self.cols + col as u32;
        // Cells of the black square, from its top-left (the tag's own frame, y down).
        let (cx, cy) = (
            (u / cell).floor() as i64,
            (f.width_at_border as f64 - 1.0 - (v / cell).floor()) as i64,
        );
        let border = (f.width_at_border as i64) - 1;
        if cx == 0 || cy == 0 || cx == border || cy == border {
            return true;
        }
        let code = f.code_data[id as usize % f.code_data.len()];
        let n = f.nbits;
        for i in 0..n {
            if i64::from(f.bit_x[i]) == cx && i64::from(f.bit_y[i]) == cy {
                return (code >> (n - 1 - i)) & 1 == 0;
            }
        }
        false
    }
}

/// The tags of `board` in `rgb` (8-bit sRGB, the lens's size), their corners ordered with the
/// board's positions; what else was seen in the notes.
///
/// # Errors
/// No tag of the board in view (naming the ids that were), or the detector's own error.
pub fn find_tags(rgb: &[u8], lens: &Lens, board: &TagBoard) -> Result<BoardCorners, String> {
    let (w, h) = (lens.width as usize, lens.height as usize);
    let gray: Vec<u8> = rgb
        .chunks_exact(3)
        .map(|p| {
            ((54 * u32::from(p[0]) + 183 * u32::from(p[1]) + 19 * u32::from(p[2]) + 128) >> 8) as u8
        })
        .collect();
    let size = kornia_image::ImageSize {
        width: w,
        height: h,
    };
    let smooth = super::corners::Gray::from_srgb8(w, h, rgb).smoothed(super::corners::SMOOTHING);
    let img = kornia_image::Image::<u8, 1>::new(size, gray).map_err(|e| e.to_string())?;
    let config = DecodeTagsConfig::new(vec![TagFamilyKind::Tag36H11]).map_err(|e| e.to_string())?;
    let mut decoder = AprilTagDecoder::new(config, size).map_err(|e| e.to_string())?;
    let found = decoder.decode(&img).map_err(|e| e.to_string())?;
    let (mut image, mut boardpts, mut pairs) = (Vec::new(), Vec::new(), Vec::new());
    let (mut used, mut others) = (Vec::new(), Vec::new());
    for d in &found {
        let id = u32::from(d.id);
        let Some(corners) = board.corners(id).filter(|_| d.hamming <= MAX_HAMMING) else {
            others.push(id);
            continue;
        };
        // kornia's quad: top-right, bottom-right, bottom-left, top-left of the tag as printed.
        let q = d.quad.corners;
        let px = [q[3], q[0], q[1], q[2]].map(|p| DVec2::new(f64::from(p.x), f64::from(p.y)));
        // A cell's size in pixels: the quad's mean side over the 8 cells of the black square.
        let cell = (0..4)
            .map(|k| (px[k] - px[(k + 1) % 4]).length())
            .sum::<f64>()
            / 32.0;
        let window = ((REFINE_SHARE * cell).round() as i32).clamp(2, 8);
        for (p, b) in px.iter().zip(corners) {
            // The square's corner refined as cornerSubPix does, kept where it stays within a
            // third of a cell of the quad's (a corner the refinement wandered from).
            let p = match super::corners::refine_corner(&smooth, *p, window) {
                Some(r) if (r - *p).length() < cell / 3.0 => r,
                _ => *p,
            };
            let Some(n) = lens.unproject(p).filter(|n| n.z > 1e-9) else {
                continue;
            };
            image.push(p);
            boardpts.push(b);
            pairs.push((b, DVec2::new(n.x / n.z, n.y / n.z)));
        }
        used.push(id);
    }
    if used.is_empty() {
        return Err(if others.is_empty() {
            format!(
                "no 36h11 tag found (the board has {} tags, ids 0-{}): is it in view, lit and in \
                 focus?",
                board.tags(),
                board.tags() - 1
            )
        } else {
            others.sort_unstable();
            format!(
                "found 36h11 tags {others:?}, none of the board's ids 0-{}: is --marker right?",
                board.tags() - 1
            )
        });
    }
    let homography = fit_homography(&pairs).ok_or("the tags' corners are degenerate")?;
    used.sort_unstable();
    let mut notes = vec![format!(
        "{} of the board's {} tags found (ids {used:?})",
        used.len(),
        board.tags()
    )];
    if !others.is_empty() {
        others.sort_unstable();
        notes.push(format!("tags not of the board left out: ids {others:?}"));
    }
    Ok(BoardCorners {
        image,
        board: boardpts,
        homography,
        notes,
    })
}

/// The pose of `board` in `rgb` through `lens`, with the notes of [`find_tags`].
///
/// # Errors
/// As [`find_tags`], or a pose that does not converge.
pub fn find_tag_pose(
    rgb: &[u8],
    lens: &Lens,
    board: &TagBoard,
) -> Result<(MarkerPose, Vec<String>), String> {
    let corners = find_tags(rgb, lens, board)?;
    let pose = solve_pose(lens, &corners).ok_or("the pose did not converge")?;
    Ok((pose, corners.notes))
}
