//! Camera pose from a printed checkerboard lying on the ground (`relight calib pose`): the
//! board's inner corners found in a camera frame ([`corners`]), ordered into the board's lattice
//! by one homography of the ground plane grown from a seed quad, the board's colours deciding its
//! orientation ([`lattice`]), and the pose solved from the homography and refined by
//! Levenberg–Marquardt on the reprojection error through the pipeline's own lens model,
//! distortion included ([`pose`]) — [`find_pose`] does it all.
//!
//! The board's frame is the scene frame it defines: origin at the board's centre, `x` along its
//! `cols` squares, `y` along its `rows`, `z` up out of the ground; the square at `x, y < 0`
//! (the corner where both are lowest) is black, and its neighbours alternate.

pub mod apriltag;
mod board;
pub mod corners;
pub mod homography;
pub mod lattice;
pub mod pose;
pub mod still;

pub use board::Board;
pub use lattice::{BoardCorners, order_corners};
pub use pose::{MarkerPose, solve_pose};
pub use still::{PoseSpread, mean_pose};

/// The board's pose in `rgb` (8-bit sRGB, the lens's size) seen through `lens`.
///
/// # Errors
/// Why no board was found, as text (the caller names the frame).
pub fn find_pose(
    rgb: &[u8],
    lens: &crate::lens::Lens,
    board: &Board,
) -> Result<MarkerPose, String> {
    find_board(rgb, lens, board).map(|(pose, _)| pose)
}

/// [`find_pose`], with what a user should know about how the board was found
/// ([`BoardCorners::notes`]: other boards in view).
///
/// # Errors
/// As [`find_pose`].
pub fn find_board(
    rgb: &[u8],
    lens: &crate::lens::Lens,
    board: &Board,
) -> Result<(MarkerPose, Vec<String>), String> {
    let gray = corners::Gray::from_srgb8(lens.width as usize, lens.height as usize, rgb);
    let smooth = gray.smoothed(corners::SMOOTHING);
    let found = corners::find_corners_smoothed(&smooth);
    let ordered =
        lattice::order_smoothed(&found, lens, board, &gray, smooth).map_err(|e| e.to_string())?;
    let pose = solve_pose(lens, &ordered).ok_or_else(|| "the pose did not converge".to_string())?;
    Ok((pose, ordered.notes))
}

/// A printed marker: a checkerboard or a board of AprilTags (`--marker`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Marker {
    /// `checker:COLSxROWS`.
    Checker(Board),
    /// `apriltag:36h11[:COLSxROWS]`.
    Tags(apriltag::TagBoard),
}

impl Marker {
    /// Parse `--marker` with `--size` (a checkerboard's square, or a tag's black square, metres).
    ///
    /// # Errors
    /// What is wrong with the text or the numbers.
    pub fn parse(marker: &str, size: f64) -> Result<Self, String> {
        if marker.starts_with("apriltag:") {
            apriltag::TagBoard::parse(marker, size).map(Self::Tags)
        } else if marker.starts_with("checker:") {
            Board::parse(marker, size).map(Self::Checker)
        } else {
            Err(format!(
                "--marker {marker:?}: expected checker:COLSxROWS (squares, e.g. checker:9x6) or \
                 apriltag:36h11[:COLSxROWS] (tags)"
            ))
        }
    }

    /// The marker's pose in `rgb` through `lens`, and what a user should know of how it was
    /// found.
    ///
    /// # Errors
    /// Why it was not found, as text (the caller names the frame).
    pub fn find(
        &self,
        rgb: &[u8],
        lens: &crate::lens::Lens,
    ) -> Result<(MarkerPose, Vec<String>), String> {
        match self {
            Self::Checker(b) => find_board(rgb, lens, b),
            Self::Tags(b) => apriltag::find_tag_pose(rgb, lens, b),
        }
    }

    /// The marker to print, `px` pixels a square (checkerboard) or a tag cell (tags).
    ///
    /// # Errors
    /// If a tag family's tables cannot be had.
    pub fn image(&self, px: u32) -> Result<image::RgbImage, String> {
        match self {
            Self::Checker(b) => Ok(b.image(px)),
            Self::Tags(b) => b.image(px),
        }
    }

    /// What it is, in words.
    pub fn describe(&self) -> String {
        match self {
            Self::Checker(b) => format!("the {}x{} checkerboard", b.cols, b.rows),
            Self::Tags(b) => format!("the {}x{} board of 36h11 tags", b.cols, b.rows),
        }
    }
}
