//! The composite split by rate: what changes with the lighting is computed once per lighting
//! update, what changes with the camera once per frame.
//!
//! Between two lighting updates everything [`Compositor::composite`] computes except the camera
//! frame's own bytes is fixed: the object pixels' encoded bytes and each influence pixel's ratio
//! `g = I_o/I_s = 1 − D/S` (per channel). [`Compositor::gain_map`] computes both per update into a
//! [`GainMap`]; per camera frame [`Compositor::apply`] is only
//!
//! ```text
//! out = C;   out[object] = bytes;   out[influence] = encode(decode(C) · ĝ)
//! ```
//!
//! over runs of contiguous pixels in raster order (a [`CompositePlan`], built once per bundle), in
//! parallel over bands of rows, with no allocation.
//!
//! **Quantization.** `ĝ` is a `u16` in Q2.14 ([`GAIN_ONE`] = 2¹⁴): gains up to [`MAX_GAIN`], which
//! leaves headroom above 1 for a bake with interreflection, where the object brightens the floor.
//! `|ĝ − g| ≤ 2⁻¹⁵`, so `|decode(C)·ĝ − decode(C)·g| ≤ 2⁻¹⁵ ≈ 3.1e-5`, a tenth of the narrowest
//! 8-bit sRGB code's linear width (3.0e-4, code 0 → 1): the output differs from
//! [`Compositor::composite`] by at most one code value, and only where the exact product lies
//! within 3.1e-5 of a code's threshold. A gain of exactly 1 keeps the camera's byte bit for bit.

use super::{CompositeError, Compositor, shadow_ratio};
use crate::blend::BlendSums;
use crate::bundle::Bundle;
use rayon::prelude::*;

/// The gain 1 in Q2.14.
pub const GAIN_ONE: u16 = 1 << 14;

/// Largest gain a [`GainMap`] holds (`u16::MAX / GAIN_ONE`).
pub const MAX_GAIN: f32 = u16::MAX as f32 / GAIN_ONE as f32;

/// Rows per parallel band of [`Compositor::apply`]: bands of a 640-pixel row are 30 KB, big enough
/// that a task's overhead (≈ 1 µs) is small against its copy.
pub const BAND_ROWS: usize = 16;

/// A run of pixels of one class in one row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Run {
    /// First pixel (`y·width + x`).
    start: u32,
    /// Pixels.
    len: u32,
    /// Index of its first pixel among its class's pixels in raster order.
    data: u32,
    /// Object (true) or influence pixels.
    object: bool,
}

/// The raster layout of a bundle's region: its pixels as runs per row, and where each pixel sits
/// in the bundle's storage order. Built once per bundle.
#[derive(Debug, Clone)]
pub struct CompositePlan {
    width: u32,
    height: u32,
    runs: Vec<Run>,
    /// `band_runs[b]..band_runs[b + 1]` are the runs of band `b` ([`BAND_ROWS`] rows).
    band_runs: Vec<u32>,
    /// Storage index of each object pixel, in raster order.
    object_order: Vec<u32>,
    /// Storage index of each influence pixel, in raster order.
    influence_order: Vec<u32>,
}

/// Per lighting update: the gains of the influence pixels and the object pixels' bytes, both in
/// the plan's raster order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GainMap {
    /// Q2.14 gain per influence pixel and channel.
    pub gains: Vec<u16>,
    /// sRGB bytes per object pixel and channel.
    pub object: Vec<u8>,
}

impl GainMap {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        2 * self.gains.len() + self.object.len()
    }
}

/// `g` in Q2.14, rounded, clamped to `[0, MAX_GAIN]` (NaN: 1, as [`shadow_ratio`] gives it).
#[inline]
pub fn quantize_gain(g: f32) -> u16 {
    if g.is_nan() {
        return GAIN_ONE;
    }
    (g.clamp(0.0, MAX_GAIN) * f32::from(GAIN_ONE) + 0.5) as u16
}

impl CompositePlan {
    /// The plan of `bundle`'s region.
    pub fn new(bundle: &Bundle) -> Self {
        let h = bundle.header();
        let (w, ht) = (h.width, h.height);
        let region = bundle.region();
        // Class and storage index of every region pixel, in raster order.
        let n = w as usize * ht as usize;
        let mut slot = vec![u32::MAX; n];
        let mut is_object = vec![false; n];
        for (k, &p) in region.object.pixels.iter().enumerate() {
            slot[p as usize] = k as u32;
            is_object[p as usize] = true;
        }
        for (k, &p) in region.influence.pixels.iter().enumerate() {
            slot[p as usize] = k as u32;
        }
        let (mut object_order, mut influence_order) = (Vec::new(), Vec::new());
        let mut runs: Vec<Run> = Vec::new();
        let mut band_runs = vec![0u32];
        for y in 0..ht as usize {
            for x in 0..w as usize {
                let p = y * w as usize + x;
                if slot[p] == u32::MAX {
                    continue;
                }
                let object = is_object[p];
                let order = if object {
                    &mut object_order
                } else {
                    &mut influence_order
                };
                let data = order.len() as u32;
                order.push(slot[p]);
                match runs.last_mut() {
                    Some(r)
                        if r.object == object
                            && (r.start + r.len) as usize == p
                            && (r.start as usize) / w as usize == y =>
                    {
                        r.len += 1
                    }
                    _ => runs.push(Run {
                        start: p as u32,
                        len: 1,
                        data,
                        object,
                    }),
                }
            }
            if (y + 1) % BAND_ROWS == 0 || y + 1 == ht as usize {
                band_runs.push(runs.len() as u32);
            }
        }
        Self {
            width: w,
            height: ht,
            runs,
            band_runs,
            object_order,
            influence_order,
        }
    }

    /// Runs of contiguous pixels (a measure of how well the frame streams).
    pub fn runs(&self) -> usize {
        self.runs.len()
    }

    /// The frame size.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

impl Compositor {
    /// The lighting-rate half of the composite: `sums` (a blend of `bundle`) into `map`, in
    /// `plan`'s order. Object bytes are exactly [`Compositor::composite`]'s; gains are its ratios
    /// quantized (module docs).
    ///
    /// # Errors
    /// [`CompositeError::WrongBlend`] when `sums` or `plan` is not of this bundle.
    pub fn gain_map(
        &self,
        plan: &CompositePlan,
        bundle: &Bundle,
        sums: &BlendSums,
        map: &mut GainMap,
    ) -> Result<(), CompositeError> {
        let _span = tracing::debug_span!("gain_map").entered();
        let region = bundle.region();
        let (no, ni) = (region.object.len(), region.influence.len());
        if sums.object.len() != no
            || sums.unshadowed.len() != ni
            || sums.shadow.len() != ni
            || plan.object_order.len() != no
            || plan.influence_order.len() != ni
        {
            return Err(CompositeError::WrongBlend {
                got: sums.object.len(),
                got_influence: sums.unshadowed.len().min(sums.shadow.len()),
                expected: no,
                expected_influence: ni,
            });
        }
        map.object.clear();
        map.object.extend(plan.object_order.iter().flat_map(|&k| {
            let (a, s) = (bundle.albedo(false, k as usize), sums.object[k as usize]);
            std::array::from_fn::<u8, 3, _>(|c| {
                let v = a[c] * s[c];
                if v.is_finite() {
                    self.encoder.encode(v)
                } else {
                    0
                }
            })
        }));
        map.gains.clear();
        map.gains.extend(plan.influence_order.iter().flat_map(|&k| {
            let (d, s) = (sums.shadow[k as usize], sums.unshadowed[k as usize]);
            let ratios = match self.shadow_colour {
                Some(g) => {
                    let q = shadow_ratio(
                        crate::color::luminance(glam::Vec3::from(d)),
                        crate::color::luminance(glam::Vec3::from(s)),
                    );
                    g.map(|gc| q.powf(gc))
                }
                None => std::array::from_fn(|c| shadow_ratio(d[c], s[c])),
            };
            ratios.map(quantize_gain)
        }));
        Ok(())
    }

    /// The camera-rate half: `camera` (RGB8 of `plan`'s size) with `map` into `out` (resized to
    /// the frame; no allocation once it has the capacity).
    ///
    /// # Errors
    /// [`CompositeError::WrongSize`] for a frame of another size, [`CompositeError::WrongBlend`]
    /// for a map of another plan.
    pub fn apply(
        &self,
        plan: &CompositePlan,
        map: &GainMap,
        camera: &[u8],
        width: u32,
        height: u32,
        out: &mut Vec<u8>,
    ) -> Result<(), CompositeError> {
        let _span = tracing::debug_span!("apply").entered();
        let expected = 3 * plan.width as usize * plan.height as usize;
        if (width, height) != (plan.width, plan.height) || camera.len() != expected {
            return Err(CompositeError::WrongSize {
                width: plan.width,
                height: plan.height,
                got_width: width,
                got_height: height,
                got_bytes: camera.len(),
                expected,
            });
        }
        if map.gains.len() != 3 * plan.influence_order.len()
            || map.object.len() != 3 * plan.object_order.len()
        {
            return Err(CompositeError::WrongBlend {
                got: map.object.len() / 3,
                got_influence: map.gains.len() / 3,
                expected: plan.object_order.len(),
                expected_influence: plan.influence_order.len(),
            });
        }
        out.resize(expected, 0);
        let band_bytes = 3 * plan.width as usize * BAND_ROWS;
        out.par_chunks_mut(band_bytes)
            .zip(camera.par_chunks(band_bytes))
            .enumerate()
            .for_each(|(b, (dst, src))| {
                dst.copy_from_slice(src);
                let base = b * band_bytes;
                let runs = &plan.runs[plan.band_runs[b] as usize..plan.band_runs[b + 1] as usize];
                for r in runs {
                    let o = 3 * r.start as usize - base;
                    let (len, d) = (3 * r.len as usize, 3 * r.data as usize);
                    let dst = &mut dst[o..o + len];
                    if r.object {
                        dst.copy_from_slice(&map.object[d..d + len]);
                    } else {
                        self.apply_gains(dst, &map.gains[d..d + len]);
                    }
                }
            });
        Ok(())
    }

    /// `bytes[i] = encode(decode(bytes[i]) · gains[i] / GAIN_ONE)`, a gain of one keeping the byte.
    #[inline]
    fn apply_gains(&self, bytes: &mut [u8], gains: &[u16]) {
        const INV: f32 = 1.0 / GAIN_ONE as f32;
        for (b, &g) in bytes.iter_mut().zip(gains) {
            if g != GAIN_ONE {
                *b = self
                    .encoder
                    .encode(self.decode[usize::from(*b)] * (f32::from(g) * INV));
            }
        }
    }
}
