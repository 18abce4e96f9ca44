//! Linear RGB in other primaries and white points, converted into relight's working space: linear
//! Rec. 709 (the sRGB primaries) with a D65 white.
//!
//! An RGB space is its three primaries and its white, as CIE 1931 `xy` chromaticities (what an
//! OpenEXR `chromaticities` attribute holds). Its RGB → XYZ matrix `M` has the primaries' XYZ
//! (`X = x/y`, `Y = 1`, `Z = (1−x−y)/y`) as columns, each scaled so that RGB `(1, 1, 1)` is the
//! white with `Y = 1` (SMPTE RP 177). A file in space `F` converts to the working space `W` by
//!
//! ```text
//! rgb_W = M_W⁻¹ · B(white_F → white_W) · M_F · rgb_F
//! ```
//!
//! with `B` the Bradford chromatic adaptation (the cone response `M_B`, scaled per cone by the
//! ratio of the two whites' responses): what ICC profiles and most renderers use.

use glam::{DMat3, DVec2, DVec3};

/// Three primaries and a white point, CIE 1931 `xy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chromaticities {
    /// Red primary.
    pub red: DVec2,
    /// Green primary.
    pub green: DVec2,
    /// Blue primary.
    pub blue: DVec2,
    /// White point.
    pub white: DVec2,
}

/// D65 (ITU-R BT.709), the working white.
pub const D65: DVec2 = DVec2::new(0.3127, 0.3290);

/// D50, the ICC profile connection white.
pub const D50: DVec2 = DVec2::new(0.3457, 0.3585);

/// Rec. 709 / sRGB primaries with a D65 white: relight's working space (and OpenEXR's default
/// when a file has no `chromaticities`).
pub const REC709: Chromaticities = Chromaticities {
    red: DVec2::new(0.64, 0.33),
    green: DVec2::new(0.30, 0.60),
    blue: DVec2::new(0.15, 0.06),
    white: D65,
};

/// The Bradford cone response matrix (rows: ρ, γ, β).
const BRADFORD: [[f64; 3]; 3] = [
    [0.8951, 0.2664, -0.1614],
    [-0.7502, 1.7135, 0.0367],
    [0.0389, -0.0685, 1.0296],
];

/// Why chromaticities cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("chromaticities {0:?} do not describe an RGB space (a y of 0, or primaries on one line)")]
pub struct Degenerate(pub Chromaticities);

fn xyz(c: DVec2) -> DVec3 {
    DVec3::new(c.x / c.y, 1.0, (1.0 - c.x - c.y) / c.y)
}

impl Chromaticities {
    /// Whether two spaces agree to `tol` in every coordinate (files round to 4–5 digits).
    pub fn close_to(&self, other: &Self, tol: f64) -> bool {
        [
            (self.red, other.red),
            (self.green, other.green),
            (self.blue, other.blue),
            (self.white, other.white),
        ]
        .iter()
        .all(|(a, b)| (*a - *b).abs().max_element() <= tol)
    }

    /// Its RGB → XYZ matrix (`Y` of white 1).
    ///
    /// # Errors
    /// [`Degenerate`] for a `y` of 0 or collinear primaries.
    pub fn to_xyz(&self) -> Result<DMat3, Degenerate> {
        let all = [self.red, self.green, self.blue, self.white];
        if all.iter().any(|c| !c.is_finite() || c.y.abs() <= 1e-9) {
            return Err(Degenerate(*self));
        }
        let p = DMat3::from_cols(xyz(self.red), xyz(self.green), xyz(self.blue));
        if p.determinant().abs() < 1e-9 {
            return Err(Degenerate(*self));
        }
        let s = p.inverse() * xyz(self.white);
        Ok(p * DMat3::from_diagonal(s))
    }
}

/// The Bradford adaptation of XYZ from white `from` to white `to`.
pub fn bradford(from: DVec2, to: DVec2) -> DMat3 {
    let m = DMat3::from_cols_array_2d(&BRADFORD).transpose();
    let (a, b) = (m * xyz(from), m * xyz(to));
    m.inverse() * DMat3::from_diagonal(b / a) * m
}

/// The matrix taking linear RGB of `file` to linear Rec. 709 / D65, or `None` when `file` is that
/// space already (to 1e-4, as files round).
///
/// # Errors
/// [`Degenerate`] when `file` is not an RGB space.
pub fn to_working(file: &Chromaticities) -> Result<Option<DMat3>, Degenerate> {
    if file.close_to(&REC709, 1e-4) {
        return Ok(None);
    }
    let w = REC709.to_xyz().expect("Rec. 709 is an RGB space");
    Ok(Some(
        w.inverse() * bradford(file.white, REC709.white) * file.to_xyz()?,
    ))
}
