//! Checkerboard corners in a camera frame: saddle points of the image's intensity.
//!
//! On a Gaussian-smoothed luminance `I` (σ = [`SMOOTHING`] pixels) an x-junction of a checkerboard
//! is a saddle, where the Hessian's determinant is most negative: the response is
//! `s = I_xy² − I_xx I_yy`, taken at its local maxima above a fraction of the frame's largest.
//! Each candidate is refined to subpixel by the gradient-orthogonality condition (the
//! `cornerSubPix` of OpenCV): every gradient `g(p)` near a corner `q` is orthogonal to `p − q`,
//! so `q = (Σ g gᵀ)⁻¹ Σ g gᵀ p` over a Gaussian-weighted window, iterated. A candidate whose ring
//! of samples around it is not two periods of dark and light a turn (an edge, or one square's
//! corner, is one) is not an x-junction and is dropped.

use glam::{DMat2, DVec2};

/// Gaussian σ of the smoothing, pixels.
pub const SMOOTHING: f64 = 1.2;

/// Half side of the refinement window for a detection, pixels.
pub const WINDOW: i32 = 4;

/// Radius of the ring a detection's x-junction test reads, pixels.
pub const RING: f64 = 3.0;

/// Where the lattice knows the squares' size, its window's half side and its ring's radius are
/// this share of the spacing between corners (in pixels), at least [`WINDOW`] and [`RING`] and
/// at most [`MAX_WINDOW`]: on a board near the camera a corner's blur and the print's rounding
/// fill a 3-pixel ring (OpenCV's `cornerSubPix` takes an 11-pixel half window on these photos).
pub const SPACING_SHARE: f64 = 0.25;

/// The largest half window and ring, pixels.
pub const MAX_WINDOW: i32 = 9;

/// A luminance image, row-major.
#[derive(Debug, Clone)]
pub struct Gray {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Values.
    pub v: Vec<f32>,
}

impl Gray {
    /// The luminance of 8-bit sRGB bytes (linear Rec. 709 weights).
    pub fn from_srgb8(width: usize, height: usize, rgb: &[u8]) -> Self {
        let lut: Vec<f32> = (0..=255u8)
            .map(|c| crate::color::srgb_to_linear(f32::from(c) / 255.0))
            .collect();
        let v = rgb
            .chunks_exact(3)
            .map(|p| {
                0.2126 * lut[p[0] as usize]
                    + 0.7152 * lut[p[1] as usize]
                    + 0.0722 * lut[p[2] as usize]
            })
            .collect();
        Self { width, height, v }
    }

    fn at(&self, x: i64, y: i64) -> f32 {
        let x = x.clamp(0, self.width as i64 - 1) as usize;
        let y = y.clamp(0, self.height as i64 - 1) as usize;
        self.v[y * self.width + x]
    }

    /// Bilinear value at `px` (pixel coordinates: the centre of pixel `x` at `x + 0.5`), the
    /// nearest edge pixel's beyond the frame.
    pub fn sample(&self, px: DVec2) -> f64 {
        bilinear(self, px - DVec2::splat(0.5))
    }

    /// Separable Gaussian of σ `sigma`.
    pub fn smoothed(&self, sigma: f64) -> Self {
        let r = (3.0 * sigma).ceil() as i64;
        let k: Vec<f32> = (-r..=r)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
            .collect();
        let sum: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|v| v / sum).collect();
        let (w, h) = (self.width as i64, self.height as i64);
        let mut tmp = vec![0.0f32; self.v.len()];
        for y in 0..h {
            for x in 0..w {
                tmp[(y * w + x) as usize] = (-r..=r)
                    .map(|i| k[(i + r) as usize] * self.at(x + i, y))
                    .sum();
            }
        }
        let t = Self {
            width: self.width,
            height: self.height,
            v: tmp,
        };
        let mut out = vec![0.0f32; self.v.len()];
        for y in 0..h {
            for x in 0..w {
                out[(y * w + x) as usize] =
                    (-r..=r).map(|i| k[(i + r) as usize] * t.at(x, y + i)).sum();
            }
        }
        Self {
            width: self.width,
            height: self.height,
            v: out,
        }
    }
}

/// Subpixel saddle points of `gray` (pixel coordinates, the centre of pixel `x` at `x + 0.5`),
/// strongest first.
pub fn find_corners(gray: &Gray) -> Vec<DVec2> {
    find_corners_smoothed(&gray.smoothed(SMOOTHING))
}

/// [`find_corners`] on a frame already smoothed by [`SMOOTHING`].
pub fn find_corners_smoothed(s: &Gray) -> Vec<DVec2> {
    let (w, h) = (s.width as i64, s.height as i64);
    let mut response = vec![0.0f32; s.v.len()];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let c = s.at(x, y);
            let ixx = s.at(x + 1, y) - 2.0 * c + s.at(x - 1, y);
            let iyy = s.at(x, y + 1) - 2.0 * c + s.at(x, y - 1);
            let ixy = 0.25
                * (s.at(x + 1, y + 1) - s.at(x + 1, y - 1) - s.at(x - 1, y + 1)
                    + s.at(x - 1, y - 1));
            response[(y * w + x) as usize] = (ixy * ixy - ixx * iyy).max(0.0);
        }
    }
    let top = response.iter().copied().fold(0.0f32, f32::max);
    if top <= 0.0 {
        return Vec::new();
    }
    let floor = 0.05 * top;
    let r = 3i64;
    let mut found: Vec<(f32, DVec2)> = Vec::new();
    for y in r..h - r {
        for x in r..w - r {
            let v = response[(y * w + x) as usize];
            if v < floor {
                continue;
            }
            let mut is_max = true;
            'n: for dy in -r..=r {
                for dx in -r..=r {
                    let u = response[((y + dy) * w + x + dx) as usize];
                    if u > v || (u == v && (dy, dx) < (0, 0)) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if !is_max {
                continue;
            }
            if let Some(q) = refine(s, DVec2::new(x as f64, y as f64), WINDOW, MAX_MOVE)
                && is_x_junction(s, q, RING, DETECTION_HARMONIC_RATIO)
            {
                found.push((v, q + DVec2::splat(0.5)));
            }
        }
    }
    found.sort_by(|a, b| b.0.total_cmp(&a.0));
    found.into_iter().map(|(_, q)| q).collect()
}

/// The x-junction nearest `px` (pixel coordinates, as [`find_corners`] gives them) in `smooth`
/// (the frame smoothed by [`SMOOTHING`]) on a board whose corners are `spacing` pixels apart:
/// the refinement started there, kept when it converges within 3 pixels on a point whose ring
/// alternates as an x-junction's does, window and ring scaled by [`SPACING_SHARE`]. How the
/// lattice finds a corner the saddle response left out (under a hand's shadow, at low contrast,
/// blurred) and refines every corner it takes (as `cornerSubPix` after OpenCV's quads).
pub fn refine_at(smooth: &Gray, px: DVec2, spacing: f64) -> Option<DVec2> {
    let scaled = SPACING_SHARE * spacing;
    let window = (scaled.round() as i32).clamp(WINDOW, MAX_WINDOW);
    let ring = scaled.clamp(RING, f64::from(MAX_WINDOW));
    let q = refine(smooth, px - DVec2::splat(0.5), window, MAX_MOVE)?;
    is_x_junction(smooth, q, ring, LATTICE_HARMONIC_RATIO).then(|| q + DVec2::splat(0.5))
}

/// Any corner nearest `px` (pixel coordinates) in `smooth`, an x-junction or a square's corner
/// against its surround (a tag's): the gradient-orthogonality refinement over a window of half
/// side `window`, without the x-junction test.
pub fn refine_corner(smooth: &Gray, px: DVec2, window: i32) -> Option<DVec2> {
    refine_within(smooth, px, window, MAX_MOVE)
}

/// [`refine_corner`], kept when it converges within `max_move` pixels of `px`.
pub fn refine_within(smooth: &Gray, px: DVec2, window: i32, max_move: f64) -> Option<DVec2> {
    refine(smooth, px - DVec2::splat(0.5), window, max_move).map(|q| q + DVec2::splat(0.5))
}

/// How far (pixels) a refinement may move from where it started and be kept.
pub const MAX_MOVE: f64 = 3.0;

/// Bilinear value of `s` at continuous pixel-index coordinates `p`.
fn bilinear(s: &Gray, p: DVec2) -> f64 {
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (fx, fy) = (p.x - x0, p.y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let a = f64::from(s.at(x0, y0));
    let b = f64::from(s.at(x0 + 1, y0));
    let c = f64::from(s.at(x0, y0 + 1));
    let d = f64::from(s.at(x0 + 1, y0 + 1));
    a * (1.0 - fx) * (1.0 - fy) + b * fx * (1.0 - fy) + c * (1.0 - fx) * fy + d * fx * fy
}

/// The gradient-orthogonality refinement from `q0` (pixel-index coordinates) over a window of
/// half side `window`, Gaussian-weighted with σ of 0.6 of it; `None` when it moves further than
/// `max_move` or the window's gradients leave the corner undetermined.
fn refine(s: &Gray, q0: DVec2, window: i32, max_move: f64) -> Option<DVec2> {
    let sigma = 0.6 * f64::from(window);
    let mut q = q0;
    for _ in 0..20 {
        let (mut a, mut b) = (DMat2::ZERO, DVec2::ZERO);
        for dy in -window..=window {
            for dx in -window..=window {
                let p = q + DVec2::new(f64::from(dx), f64::from(dy));
                let g = DVec2::new(
                    0.5 * (bilinear(s, p + DVec2::X) - bilinear(s, p - DVec2::X)),
                    0.5 * (bilinear(s, p + DVec2::Y) - bilinear(s, p - DVec2::Y)),
                );
                // A Gaussian weight keeps the window's far edges (the next corners) out.
                let wgt = (-(f64::from(dx * dx + dy * dy)) / (2.0 * sigma * sigma)).exp();
                let ggt = DMat2::from_cols(g * g.x, g * g.y) * wgt;
                a += ggt;
                b += ggt * p;
            }
        }
        if a.determinant().abs() < 1e-18 {
            return None;
        }
        let next = a.inverse() * b;
        let step = (next - q).length();
        q = next;
        if (q - q0).length() > max_move {
            return None;
        }
        if step < 1e-3 {
            break;
        }
    }
    Some(q)
}

/// A detection's ring must have its second angular harmonic this many times its first.
pub const DETECTION_HARMONIC_RATIO: f64 = 2.0;

/// A corner refined where a lattice predicts one needs its second harmonic only above its first:
/// the lattice's test of the squares around it is the stronger check, and a board's two light
/// squares under uneven light (one in a hand's shadow) differ enough in linear luminance to give
/// a true corner a first harmonic of half its second (measured on OpenCV's `right07.jpg`).
pub const LATTICE_HARMONIC_RATIO: f64 = 1.0;

/// Whether the ring around `q` alternates dark, light, dark, light (an x-junction): on 16 samples
/// at `ring` pixels, the second angular harmonic (two periods a turn) is `ratio` times the first (an
/// edge, or one square's corner, is one period), with a contrast of at least a tenth of the mean.
fn is_x_junction(s: &Gray, q: DVec2, ring: f64, ratio: f64) -> bool {
    let n = 16;
    let (mut mean, mut a1, mut a2) = (0.0, DVec2::ZERO, DVec2::ZERO);
    for k in 0..n {
        let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
        let v = bilinear(s, q + DVec2::new(a.cos(), a.sin()) * ring);
        mean += v;
        a1 += DVec2::new(a.cos(), a.sin()) * v;
        a2 += DVec2::new((2.0 * a).cos(), (2.0 * a).sin()) * v;
    }
    let (mean, a1, a2) = (
        mean / f64::from(n),
        a1.length() * 2.0 / f64::from(n),
        a2.length() * 2.0 / f64::from(n),
    );
    mean > 0.0 && a2 > ratio * a1 && a2 > 0.1 * mean
}
