//! Misregistration at a glance (`relight calib check`): the scene model's predictions drawn onto a
//! camera frame — the object's silhouette, the outline of the shadow it casts under a light, and
//! line segments (the ground frame's axes) — so that a wrong camera pose, probe orientation or
//! scale shows as outlines that miss the frame's own edges.
//!
//! - **Silhouette**: object pixels with a 4-neighbour that is not an object pixel.
//! - **Shadow outline**: influence pixels whose luminance ratio `I_o/I_s` is below
//!   [`SHADOW_EDGE`] with a 4-neighbour at or above it (or outside the region): the predicted
//!   shadow's edge, drawn where a real shadow of the same light would have its edge.
//! - **Segments**: drawn one pixel wide, sampled every half pixel.

use super::shadow_ratio;
use crate::blend::BlendSums;
use crate::bundle::{Bundle, PixelClass};
use glam::{DVec2, Vec3};

/// The ratio at which the shadow's outline is drawn (half the depth of a 40 % shadow: the edge a
/// viewer sees).
pub const SHADOW_EDGE: f32 = 0.8;

/// Colour of the silhouette (cyan).
pub const SILHOUETTE: [u8; 3] = [0, 255, 255];

/// Colour of the shadow's outline (magenta).
pub const SHADOW_OUTLINE: [u8; 3] = [255, 0, 255];

/// Colour of the observed pixels the solved light does not explain, on a frame that does not fit
/// the modelled scene (amber; the light from shadows' scene-fit check).
pub const MISFIT: [u8; 3] = [255, 176, 0];

/// What [`draw`] drew, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Drawn {
    /// Silhouette pixels.
    pub silhouette: usize,
    /// Shadow-outline pixels.
    pub shadow: usize,
    /// Segment pixels.
    pub segments: usize,
}

/// Per pixel of the frame: whether it is in the predicted shadow (ratio below [`SHADOW_EDGE`]).
pub fn shadow_mask(bundle: &Bundle, sums: &BlendSums) -> Vec<bool> {
    let h = bundle.header();
    let mut mask = vec![false; h.width as usize * h.height as usize];
    let region = bundle.region();
    for (k, &p) in region.influence.pixels.iter().enumerate() {
        let (d, s) = (
            crate::color::luminance(Vec3::from(sums.shadow[k])),
            crate::color::luminance(Vec3::from(sums.unshadowed[k])),
        );
        mask[p as usize] = shadow_ratio(d, s) < SHADOW_EDGE;
    }
    mask
}

/// The pixels of `mask` (`width × height`) with a 4-neighbour outside it.
pub fn outline(mask: &[bool], width: u32, height: u32) -> Vec<usize> {
    let (w, h) = (width as usize, height as usize);
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            if !mask[p] {
                continue;
            }
            let edge = (x == 0 || !mask[p - 1])
                || (x + 1 == w || !mask[p + 1])
                || (y == 0 || !mask[p - w])
                || (y + 1 == h || !mask[p + w]);
            if edge {
                out.push(p);
            }
        }
    }
    out
}

/// Draw the silhouette of `bundle`'s object, the outline of its shadow under the light blended
/// in `sums`, and `segments` (pixel positions and a colour) onto `frame` (RGB8 of the bundle's
/// size).
///
/// # Panics
/// If `frame` is not the bundle's size or `sums` not of the bundle.
pub fn draw(
    bundle: &Bundle,
    sums: &BlendSums,
    segments: &[(DVec2, DVec2, [u8; 3])],
    frame: &mut [u8],
) -> Drawn {
    let h = bundle.header();
    let (w, ht) = (h.width, h.height);
    assert_eq!(frame.len(), 3 * w as usize * ht as usize, "frame size");
    let mut put = |p: usize, c: [u8; 3]| frame[3 * p..3 * p + 3].copy_from_slice(&c);
    let object: Vec<bool> = bundle
        .class_map()
        .iter()
        .map(|&c| c == PixelClass::Object as u8)
        .collect();
    let mut drawn = Drawn::default();
    let shadow = outline(&shadow_mask(bundle, sums), w, ht);
    for &p in &shadow {
        put(p, SHADOW_OUTLINE);
    }
    drawn.shadow = shadow.len();
    let silhouette = outline(&object, w, ht);
    for &p in &silhouette {
        put(p, SILHOUETTE);
    }
    drawn.silhouette = silhouette.len();
    for &(a, b, c) in segments {
        let steps = (2.0 * (b - a).length()).ceil().max(1.0) as usize;
        let mut last = None;
        for i in 0..=steps {
            let q = a + (b - a) * (i as f64 / steps as f64);
            if q.x < 0.0 || q.y < 0.0 || q.x >= f64::from(w) || q.y >= f64::from(ht) {
                continue;
            }
            let p = q.y as usize * w as usize + q.x as usize;
            if last != Some(p) {
                put(p, c);
                drawn.segments += 1;
                last = Some(p);
            }
        }
    }
    drawn
}

/// The overlay of a live run (`relight run --overlay`): the silhouette (fixed) and the outline of
/// the shadow in the current gain map (redrawn when the lighting changes), drawn on every
/// composited frame.
#[derive(Debug, Clone)]
pub struct LiveOverlay {
    /// The plan's [`super::CompositePlan::pixel_slots`], kept: an update reads them all.
    slots: Vec<u32>,
    size: (u32, u32),
    silhouette: Vec<usize>,
    shadow: Vec<usize>,
    version: Option<u64>,
    mask: Vec<bool>,
    /// The misfitting observed pixels of the last update that did not fit the scene (none when
    /// it fit).
    misfit: Vec<usize>,
}

impl LiveOverlay {
    /// The overlay of `plan`'s region.
    pub fn new(plan: &super::CompositePlan) -> Self {
        let (w, h) = plan.size();
        let slots = plan.pixel_slots();
        let object: Vec<bool> = slots
            .iter()
            .map(|&s| s != super::SLOT_NONE && s & super::SLOT_OBJECT != 0)
            .collect();
        Self {
            silhouette: outline(&object, w, h),
            slots,
            size: (w, h),
            shadow: Vec::new(),
            version: None,
            mask: Vec::new(),
            misfit: Vec::new(),
        }
    }

    /// The shadow's outline from `map` (update `version`, of the plan the overlay was made for),
    /// unless it is the one drawn already: influence pixels whose green gain is below
    /// [`SHADOW_EDGE`]; and the region that does not fit the modelled scene, `misfit` (frame
    /// indices, `crate::inverse::fit::SceneFit::misfit_pixels` of a frame that does not fit; empty
    /// when it fits or with a probe).
    pub fn update(&mut self, map: &super::GainMap, misfit: &[u32], version: u64) {
        if self.version == Some(version) {
            return;
        }
        self.version = Some(version);
        self.misfit.clear();
        self.misfit.extend(misfit.iter().map(|&p| p as usize));
        let below = super::quantize_gain(SHADOW_EDGE);
        let (w, h) = self.size;
        self.mask.clear();
        self.mask.extend(self.slots.iter().map(|&s| {
            s != super::SLOT_NONE
                && s & super::SLOT_OBJECT == 0
                && map
                    .gains
                    .get(3 * s as usize + 1)
                    .is_some_and(|&l| l < below)
        }));
        self.shadow = outline(&self.mask, w, h);
    }

    /// Draw it on `frame` (RGB8 of the plan's size).
    pub fn draw(&self, frame: &mut [u8]) {
        for (set, colour) in [
            (&self.misfit, MISFIT),
            (&self.shadow, SHADOW_OUTLINE),
            (&self.silhouette, SILHOUETTE),
        ] {
            for &p in set {
                if let Some(px) = frame.get_mut(3 * p..3 * p + 3) {
                    px.copy_from_slice(&colour);
                }
            }
        }
    }
}
