//! Writing images: linear RGB to sRGB PNG, and linear RGB layers to OpenEXR.

use crate::scene::linear_to_srgb;
use std::path::{Path, PathBuf};

/// Errors writing an image.
#[derive(Debug, thiserror::Error)]
#[error("cannot write image {path}: {why}")]
pub struct ImageWriteError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    pub why: String,
}

/// Write linear RGB pixels (`exposure` multiplies them first) as an 8-bit sRGB PNG.
/// NaN and negative values write as black, values above 1 as white.
///
/// # Errors
/// [`ImageWriteError`] naming the file.
///
/// # Panics
/// If `pixels.len() != width * height`.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[[f32; 3]],
    exposure: f32,
) -> Result<(), ImageWriteError> {
    assert_eq!(pixels.len(), (width * height) as usize);
    let bytes: Vec<u8> = pixels
        .iter()
        .flat_map(|p| p.map(|c| (linear_to_srgb(c * exposure) * 255.0 + 0.5) as u8))
        .collect();
    write_png_bytes(path, width, height, &bytes)
}

/// Write 8-bit RGB bytes as a PNG.
///
/// # Errors
/// [`ImageWriteError`] naming the file.
pub fn write_png_bytes(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[u8],
) -> Result<(), ImageWriteError> {
    let err = |why: String| ImageWriteError {
        path: path.to_path_buf(),
        why,
    };
    if rgb.len() != 3 * width as usize * height as usize {
        return Err(err(format!(
            "{} bytes do not make a {width}x{height} RGB image",
            rgb.len()
        )));
    }
    create_parent(path).map_err(err)?;
    image::save_buffer(path, rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| err(e.to_string()))
}

/// Create `path`'s directory if it is missing: an image that took minutes to render is not
/// lost to a missing `out/` folder.
fn create_parent(path: &Path) -> Result<(), String> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create its directory {}: {e}", dir.display())),
        None => Ok(()),
    }
}

/// Write named linear RGB layers (all `width × height`) into one OpenEXR file.
///
/// # Errors
/// [`ImageWriteError`] naming the file.
pub fn write_exr_layers(
    path: &Path,
    width: u32,
    height: u32,
    layers: &[(&str, &[[f32; 3]])],
) -> Result<(), ImageWriteError> {
    write_layers(path, width, height, None, layers)
}

/// [`write_exr_layers`] of layers that hold only raster pixels `pixels` (each layer one value per
/// entry, in that order); every other pixel is written as 0. Harmonic images of an object are
/// full-frame files whose few object pixels need not be spread over full-frame buffers first.
///
/// # Errors
/// [`ImageWriteError`] naming the file: a layer of another length, a pixel outside the image.
pub fn write_exr_layers_at(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[u32],
    layers: &[(&str, &[[f32; 3]])],
) -> Result<(), ImageWriteError> {
    write_layers(path, width, height, Some(pixels), layers)
}

fn write_layers(
    path: &Path,
    width: u32,
    height: u32,
    at: Option<&[u32]>,
    layers: &[(&str, &[[f32; 3]])],
) -> Result<(), ImageWriteError> {
    use exr::prelude::*;
    let err = |why: String| ImageWriteError {
        path: path.to_path_buf(),
        why,
    };
    let size = Vec2(width as usize, height as usize);
    // Raster index → index into a layer (u32::MAX: written as 0).
    let slots = at
        .map(|pixels| slots_of(pixels, width as usize, height as usize))
        .transpose()
        .map_err(err)?;
    let expected = at.map_or(size.area(), <[u32]>::len);
    let slots = slots.as_deref();
    let mut list = Vec::new();
    for (name, pixels) in layers {
        if pixels.len() != expected {
            return Err(err(format!(
                "layer {name} has {} pixels, expected {expected}",
                pixels.len(),
            )));
        }
        let px = *pixels;
        let channels = SpecificChannels::rgb(move |p: Vec2<usize>| {
            let i = p.y() * size.width() + p.x();
            let c = match slots {
                None => px[i],
                Some(s) => match s[i] {
                    u32::MAX => [0.0; 3],
                    k => px[k as usize],
                },
            };
            (c[0], c[1], c[2])
        });
        list.push(Layer::new(
            size,
            LayerAttributes::named(*name),
            Encoding::FAST_LOSSLESS,
            channels,
        ));
    }
    let image = Image::from_layers(
        ImageAttributes::new(IntegerBounds::from_dimensions(size)),
        list,
    );
    create_parent(path).map_err(err)?;
    image.write().to_file(path).map_err(|e| err(e.to_string()))
}

/// Read the first RGB(A) layer of an EXR file as linear RGB, row by row: `(width, height, pixels)`.
/// A file whose `chromaticities` attribute names other primaries or another white is converted
/// to linear Rec. 709 / sRGB primaries with a D65 white ([`crate::color::primaries`]).
/// Non-finite and negative values read as 0. The header's sizes are checked against
/// [`crate::bounds`] before anything is allocated (a damaged data window must not allocate its
/// claim).
///
/// # Errors
/// Why the file could not be read, as text (the caller names the file).
pub fn read_exr_rgb(path: &Path) -> Result<(usize, usize, Vec<[f32; 3]>), String> {
    use exr::prelude::*;
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file (a device, pipe or directory)".into());
    }
    let header = exr::meta::MetaData::read_from_file(path, false).map_err(|e| e.to_string())?;
    for h in &header.headers {
        let size = h.layer_size;
        crate::bounds::image("data window", size.width() as u64, size.height() as u64)
            .map_err(|e| e.to_string())?;
    }
    let image = read_first_rgba_layer_from_file(
        path,
        |res, _| {
            let (w, h) = (res.width(), res.height());
            (w, vec![[0.0f32; 3]; w * h])
        },
        |(w, px): &mut (usize, Vec<[f32; 3]>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let clean = |v: f32| if v.is_finite() && v > 0.0 { v } else { 0.0 };
            px[pos.y() * *w + pos.x()] = [clean(r), clean(g), clean(b)];
        },
    )
    .map_err(|e| e.to_string())?;
    let size = image.layer_data.size;
    let mut pixels = image.layer_data.channel_data.pixels.1;
    // Other primaries or another white: into linear Rec. 709 / D65 (`color::primaries`).
    if let Some(c) = header
        .headers
        .first()
        .and_then(|h| h.shared_attributes.chromaticities)
    {
        let v = |p: exr::math::Vec2<f32>| glam::DVec2::new(f64::from(p.0), f64::from(p.1));
        let file = crate::color::primaries::Chromaticities {
            red: v(c.red),
            green: v(c.green),
            blue: v(c.blue),
            white: v(c.white),
        };
        let m = crate::color::primaries::to_working(&file).map_err(|e| e.to_string())?;
        if let Some(m) = m {
            tracing::info!(
                "{}: chromaticities {file:?} converted to linear Rec. 709 / D65",
                path.display()
            );
            let m = m.as_mat3();
            for p in &mut pixels {
                // Colours outside Rec. 709's gamut come out negative there: clamped to 0.
                *p = (m * glam::Vec3::from(*p)).max(glam::Vec3::ZERO).to_array();
            }
        }
    }
    Ok((size.width(), size.height(), pixels))
}

/// For a `w × h` raster, each pixel's index in `pixels` (`u32::MAX` where it is not one of
/// them): the map between full-frame layers and layers that hold only some pixels.
fn slots_of(pixels: &[u32], w: usize, h: usize) -> Result<Vec<u32>, String> {
    let mut slots = vec![u32::MAX; w * h];
    for (k, &p) in pixels.iter().enumerate() {
        *slots
            .get_mut(p as usize)
            .ok_or_else(|| format!("pixel {p} is outside the {w}x{h} layers"))? = k as u32;
    }
    Ok(slots)
}

/// The data window of an EXR file's first layer, `(width, height)`, from its header alone.
///
/// # Errors
/// Why the header could not be read, as text.
pub fn exr_size(path: &Path) -> Result<(usize, usize), String> {
    let header = exr::meta::MetaData::read_from_file(path, false).map_err(|e| e.to_string())?;
    let h = header.headers.first().ok_or("the file has no layer")?;
    Ok((h.layer_size.width(), h.layer_size.height()))
}

/// Every RGB layer of an EXR file by name, values kept as written — negative ones included
/// (harmonic images are signed; [`read_exr_rgb`] reads radiance and clamps them): `(width,
/// height, [(layer name, pixels)])`. With `pick`, each layer keeps only those raster pixels, in
/// that order (a few object pixels of many full-frame layers need not all be held at once).
/// Every layer must have the file's one size.
///
/// # Errors
/// Why the file could not be read, as text (the caller names the file): unreadable, a layer of
/// another size or without a name, a picked pixel outside it, or a value that is not finite
/// (named with its layer and pixel).
pub fn read_exr_layers(path: &Path, pick: Option<&[u32]>) -> Result<ExrLayers, String> {
    use exr::prelude::*;
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file (a device, pipe or directory)".into());
    }
    let header = exr::meta::MetaData::read_from_file(path, false).map_err(|e| e.to_string())?;
    let mut size = None;
    for h in &header.headers {
        let s = h.layer_size;
        crate::bounds::image("data window", s.width() as u64, s.height() as u64)
            .map_err(|e| e.to_string())?;
        match size {
            None => size = Some((s.width(), s.height())),
            Some(first) if first != (s.width(), s.height()) => {
                return Err(format!(
                    "a layer is {}x{}, the first {}x{}: every layer must have one size",
                    s.width(),
                    s.height(),
                    first.0,
                    first.1
                ));
            }
            _ => {}
        }
    }
    let (w, h) = size.unwrap_or((0, 0));
    // Raster index → slot in a layer's vector (u32::MAX: not kept).
    let slots = pick.map(|pixels| slots_of(pixels, w, h)).transpose()?;
    let kept = pick.map_or(w * h, <[u32]>::len);
    let image = read_all_rgba_layers_from_file(
        path,
        move |_, _| vec![[f32::NAN; 3]; kept],
        move |px: &mut Vec<[f32; 3]>, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let i = pos.y() * w + pos.x();
            let slot = match &slots {
                None => i,
                Some(s) => match s[i] {
                    u32::MAX => return,
                    k => k as usize,
                },
            };
            px[slot] = [r, g, b];
        },
    )
    .map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(image.layer_data.len());
    for layer in image.layer_data {
        let name = layer
            .attributes
            .layer_name
            .as_ref()
            .map(|n| n.to_string())
            .ok_or("a layer has no name")?;
        let pixels = layer.channel_data.pixels;
        if let Some(k) = pixels.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            let i = pick.map_or(k, |p| p[k] as usize);
            return Err(format!(
                "layer {name}: pixel ({}, {}) is {:?}, not finite",
                i % w.max(1),
                i / w.max(1),
                pixels[k]
            ));
        }
        out.push((name, pixels));
    }
    Ok((w, h, out))
}

/// What [`read_exr_layers`] reads: width, height, and each layer's name and pixels.
pub type ExrLayers = (usize, usize, Vec<(String, Vec<[f32; 3]>)>);
