//! A printed checkerboard: its counts, its squares' size, where its corners lie on it, and the
//! image to print.

use serde::{Deserialize, Serialize};

/// A printed checkerboard: `cols × rows` squares of side `square` metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Board {
    /// Squares along the board's `x`.
    pub cols: u32,
    /// Squares along its `y`.
    pub rows: u32,
    /// Side of a square, metres.
    pub square: f64,
}

impl Board {
    /// Parse `checker:COLSxROWS` (squares, e.g. `checker:9x6`) with `square` metres.
    ///
    /// # Errors
    /// What is wrong with the text or the numbers.
    pub fn parse(marker: &str, square: f64) -> Result<Self, String> {
        let dims = marker.strip_prefix("checker:").ok_or_else(|| {
            format!("--marker {marker:?}: expected checker:COLSxROWS (squares, e.g. checker:9x6)")
        })?;
        let (c, r) = dims
            .split_once('x')
            .ok_or_else(|| format!("--marker {marker:?}: expected COLSxROWS after checker:"))?;
        let (cols, rows): (u32, u32) = (
            c.parse()
                .map_err(|_| format!("--marker: {c:?} is not a count"))?,
            r.parse()
                .map_err(|_| format!("--marker: {r:?} is not a count"))?,
        );
        let b = Self { cols, rows, square };
        b.check()?;
        Ok(b)
    }

    /// Check the counts and the size: at least 3 × 3 squares, one count even and one odd (so
    /// that no turn of the board looks the same), at most 64 each, a square of 1 mm to 1 m.
    ///
    /// # Errors
    /// Which value is out of range, and what is expected.
    pub fn check(&self) -> Result<(), String> {
        if !(3..=64).contains(&self.cols) || !(3..=64).contains(&self.rows) {
            return Err(format!(
                "a board of {}x{} squares: each count must be in 3..=64",
                self.cols, self.rows
            ));
        }
        if (self.cols + self.rows).is_multiple_of(2) {
            return Err(format!(
                "a board of {}x{} squares looks the same turned by 180°: make one count even and \
                 the other odd (e.g. 9x6)",
                self.cols, self.rows
            ));
        }
        if !(self.square.is_finite() && (0.001..=1.0).contains(&self.square)) {
            return Err(format!(
                "--size {}: expected the side of a square in metres, 0.001 to 1",
                self.square
            ));
        }
        Ok(())
    }

    /// Inner corners along `x` and `y`: `cols − 1`, `rows − 1`.
    pub fn inner(&self) -> (u32, u32) {
        (self.cols - 1, self.rows - 1)
    }

    /// Board-frame position (metres, `z = 0`) of inner corner `(i, j)`.
    pub fn corner(&self, i: u32, j: u32) -> [f64; 2] {
        [
            (f64::from(i + 1) - 0.5 * f64::from(self.cols)) * self.square,
            (f64::from(j + 1) - 0.5 * f64::from(self.rows)) * self.square,
        ]
    }

    /// Whether square `(c, r)` (counted from the board's lowest `x` and `y`) is black.
    pub fn is_black(&self, c: u32, r: u32) -> bool {
        (c + r).is_multiple_of(2)
    }

    /// The board as an sRGB image for printing, `px` pixels a square, with a white margin of one
    /// square; its top row is the board's highest `y` (a top-down view, `x` to the right). Also
    /// the texture a test's scene model lays on the ground.
    pub fn image(&self, px: u32) -> image::RgbImage {
        let (w, h) = ((self.cols + 2) * px, (self.rows + 2) * px);
        image::RgbImage::from_fn(w, h, |x, y| {
            let (c, r) = (x / px, (h - 1 - y) / px);
            let inside = (1..=self.cols).contains(&c) && (1..=self.rows).contains(&r);
            if inside && self.is_black(c - 1, r - 1) {
                image::Rgb([20, 20, 20])
            } else {
                image::Rgb([235, 235, 235])
            }
        })
    }

    /// Width and height of [`Board::image`] in metres (the board and its margin).
    pub fn image_size(&self) -> [f64; 2] {
        [
            f64::from(self.cols + 2) * self.square,
            f64::from(self.rows + 2) * self.square,
        ]
    }
}
