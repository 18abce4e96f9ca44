//! Lambertian materials: constant or textured albedo (linear RGB, in `[0, 1]`).

use crate::color::srgb_to_linear;
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A material as written in the pipeline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum MaterialSpec {
    /// One linear RGB albedo.
    Albedo([f32; 3]),
    /// A procedural checkerboard on the scene's x–y plane (top-down projection).
    Checker {
        /// Albedo of the even squares.
        a: [f32; 3],
        /// Albedo of the odd squares.
        b: [f32; 3],
        /// Square side, metres.
        size: f32,
    },
    /// An sRGB image projected top-down on the x–y plane (linearized on load).
    Image {
        /// PNG file, relative to the pipeline file.
        path: PathBuf,
        /// Scene x–y of the image's top-left corner, metres.
        origin: [f32; 2],
        /// Extent of the image along x and y, metres.
        size: [f32; 2],
    },
}

/// A loaded material.
#[derive(Debug, Clone, PartialEq)]
pub enum Material {
    /// Constant albedo.
    Constant(Vec3),
    /// Checkerboard.
    Checker {
        /// Even squares.
        a: Vec3,
        /// Odd squares.
        b: Vec3,
        /// Square side, metres.
        size: f32,
    },
    /// Texture in linear RGB, row-major.
    Texture {
        /// Width, texels.
        width: u32,
        /// Height, texels.
        height: u32,
        /// Texels.
        texels: Vec<Vec3>,
        /// Top-left corner, scene x–y.
        origin: Vec2,
        /// Extent, metres.
        size: Vec2,
    },
}

/// Errors loading a material.
#[derive(Debug, thiserror::Error)]
pub enum MaterialError {
    /// An albedo outside `[0, 1]` or not finite.
    #[error("albedo must be finite and within [0, 1], got {0:?}")]
    BadAlbedo([f32; 3]),
    /// A non-positive size.
    #[error("texture size must be positive, got {0}")]
    BadSize(f32),
    /// A glossy lobe that is out of range or not allowed on the part.
    #[error("{0}")]
    Specular(String),
    /// An image that cannot be read.
    #[error("cannot read texture {path}: {why}")]
    Image {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
}

fn albedo(v: [f32; 3]) -> Result<Vec3, MaterialError> {
    if v.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)) {
        Ok(Vec3::from(v))
    } else {
        Err(MaterialError::BadAlbedo(v))
    }
}

impl MaterialSpec {
    /// Load the material, reading images relative to `base`.
    ///
    /// # Errors
    /// [`MaterialError`] for albedos outside `[0,1]`, bad sizes or unreadable images.
    pub fn build(&self, base: &Path) -> Result<Material, MaterialError> {
        Ok(match self {
            MaterialSpec::Albedo(a) => Material::Constant(albedo(*a)?),
            MaterialSpec::Checker { a, b, size } => {
                if !(*size > 0.0 && size.is_finite()) {
                    return Err(MaterialError::BadSize(*size));
                }
                Material::Checker {
                    a: albedo(*a)?,
                    b: albedo(*b)?,
                    size: *size,
                }
            }
            MaterialSpec::Image { path, origin, size } => {
                let path = base.join(path);
                if let Some(bad) = size.iter().find(|s| !(**s > 0.0 && s.is_finite())) {
                    return Err(MaterialError::BadSize(*bad));
                }
                let img = image::open(&path)
                    .map_err(|e| MaterialError::Image {
                        path: path.clone(),
                        why: e.to_string(),
                    })?
                    .to_rgb8();
                let texels = img
                    .pixels()
                    .map(|p| {
                        Vec3::new(
                            srgb_to_linear(f32::from(p[0]) / 255.0),
                            srgb_to_linear(f32::from(p[1]) / 255.0),
                            srgb_to_linear(f32::from(p[2]) / 255.0),
                        )
                    })
                    .collect();
                Material::Texture {
                    width: img.width(),
                    height: img.height(),
                    texels,
                    origin: Vec2::from(*origin),
                    size: Vec2::from(*size),
                }
            }
        })
    }
}

impl Material {
    /// Albedo at scene point `p`.
    pub fn albedo_at(&self, p: Vec3) -> Vec3 {
        match self {
            Material::Constant(a) => *a,
            Material::Checker { a, b, size } => {
                let i = (p.x / size).floor() as i64 + (p.y / size).floor() as i64;
                if i.rem_euclid(2) == 0 { *a } else { *b }
            }
            Material::Texture {
                width,
                height,
                texels,
                origin,
                size,
            } => {
                // Image rows run from the top-left corner towards −y.
                let u = (p.x - origin.x) / size.x;
                let v = (origin.y - p.y) / size.y;
                let x = ((u * *width as f32) as i64).clamp(0, i64::from(*width) - 1);
                let y = ((v * *height as f32) as i64).clamp(0, i64::from(*height) - 1);
                texels[(y as usize) * (*width as usize) + x as usize]
            }
        }
    }
}
