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

/// Half side of the refinement window, pixels.
pub const WINDOW: i32 = 4;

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
    let s = gray.smoothed(SMOOTHING);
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
            if let Some(q) = refine(&s, DVec2::new(x as f64, y as f64)) {
                if is_x_junction(&s, q) {
                    found.push((v, q + DVec2::splat(0.5)));
                }
            }
        }
    }
    found.sort_by(|a, b| b.0.total_cmp(&a.0));
    found.into_iter().map(|(_, q)| q).collect()
}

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

/// The gradient-orthogonality refinement from `q0` (pixel-index coordinates).
fn refine(s: &Gray, q0: DVec2) -> Option<DVec2> {
    let mut q = q0;
    for _ in 0..20 {
        let (mut a, mut b) = (DMat2::ZERO, DVec2::ZERO);
        for dy in -WINDOW..=WINDOW {
            for dx in -WINDOW..=WINDOW {
                let p = q + DVec2::new(f64::from(dx), f64::from(dy));
                let g = DVec2::new(
                    0.5 * (bilinear(s, p + DVec2::X) - bilinear(s, p - DVec2::X)),
                    0.5 * (bilinear(s, p + DVec2::Y) - bilinear(s, p - DVec2::Y)),
                );
                // A Gaussian weight keeps the window's far edges (the next corners) out.
                let wgt = (-(f64::from(dx * dx + dy * dy)) / (2.0 * 2.5 * 2.5)).exp();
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
        if (q - q0).length() > 3.0 {
            return None;
        }
        if step < 1e-3 {
            break;
        }
    }
    Some(q)
}

/// Whether the ring around `q` alternates dark, light, dark, light (an x-junction): on 16 samples
/// at 3 pixels, the second angular harmonic (two periods a turn) dominates the first (an edge, or
/// one square's corner, is one period), with a contrast of at least a tenth of the mean.
fn is_x_junction(s: &Gray, q: DVec2) -> bool {
    let n = 16;
    let (mut mean, mut a1, mut a2) = (0.0, DVec2::ZERO, DVec2::ZERO);
    for k in 0..n {
        let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
        let v = bilinear(s, q + DVec2::new(a.cos(), a.sin()) * 3.0);
        mean += v;
        a1 += DVec2::new(a.cos(), a.sin()) * v;
        a2 += DVec2::new((2.0 * a).cos(), (2.0 * a).sin()) * v;
    }
    let (mean, a1, a2) = (
        mean / f64::from(n),
        a1.length() * 2.0 / f64::from(n),
        a2.length() * 2.0 / f64::from(n),
    );
    mean > 0.0 && a2 > 2.0 * a1 && a2 > 0.1 * mean
}
