//! The flicker of a run's composites: the relative temporal standard deviation of the
//! composite's mean linear value over its shadowed pixels, and over its object pixels.
//!
//! The sets are fixed at the first lit frame (so that a moving mask does not count as flicker):
//! *shadowed* are the influence pixels whose gain is below [`SHADOWED_BELOW`] in every channel of
//! that frame's gain map, *object* the bundle's object pixels; each at most [`MAX_PIXELS`], evenly
//! strided. Per frame the mean of the decoded bytes over each set; over the run
//! `std(means)/mean(means)` (Welford), after the first [`SKIP_FRAMES`] composites (the light
//! filter's warm-up). A mean over thousands of pixels averages the camera's own per-pixel noise
//! away, so what is left is the light's: under a static sky it is the flicker a viewer sees;
//! under a moving one it also holds the sky's real change.

use crate::composite::{CompositePlan, GainMap, SLOT_NONE, SLOT_OBJECT, quantize_gain};
use serde::Serialize;

/// A pixel is shadowed below this gain (a shadow at least 5 % deep).
pub const SHADOWED_BELOW: f32 = 0.95;

/// Pixels of a set at most: a frame's cost stays near 20 µs at any size, and the camera's own
/// noise (≈ 1.2 codes a pixel) averages to ≈ 0.013 codes in the mean, a floor of ≈ 0.03 % on the
/// metric.
pub const MAX_PIXELS: usize = 1 << 13;

/// Composites not counted at the start.
pub const SKIP_FRAMES: u64 = 30;

/// The flicker in the run report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Flicker {
    /// Relative temporal standard deviation of the shadowed pixels' mean, % (0 when there are
    /// none: `shadow_pixels` says so, e.g. under an overcast sky).
    pub shadow_pct: f64,
    /// The same for the object pixels, %.
    pub object_pct: f64,
    /// Frames counted.
    pub frames: u64,
    /// Pixels in each set.
    pub shadow_pixels: usize,
    /// Object pixels counted.
    pub object_pixels: usize,
}

#[derive(Debug, Default, Clone, Copy)]
struct Welford {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Welford {
    fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }

    /// `std/mean`, % (0 for fewer than two samples or a zero mean).
    fn relative_pct(&self) -> f64 {
        if self.n < 2 || self.mean <= 0.0 {
            return 0.0;
        }
        100.0 * (self.m2 / (self.n - 1) as f64).sqrt() / self.mean
    }
}

/// The compositor's meter ([module docs](self)).
#[derive(Debug)]
pub struct FlickerMeter {
    /// Byte offsets of the pixels of each set (`3·p`), chosen at the first lit frame.
    sets: Option<[Vec<usize>; 2]>,
    stats: [Welford; 2],
    seen: u64,
    decode: [f32; 256],
}

impl Default for FlickerMeter {
    fn default() -> Self {
        Self {
            sets: None,
            stats: Default::default(),
            seen: 0,
            decode: crate::color::srgb8_to_linear_table(),
        }
    }
}

impl FlickerMeter {
    /// Count one composite `frame` (RGB8 of `plan`'s size) made with `map`.
    pub fn observe(&mut self, plan: &CompositePlan, map: &GainMap, frame: &[u8]) {
        self.seen += 1;
        let sets = self
            .sets
            .get_or_insert_with(|| watched_pixels(plan, map, MAX_PIXELS));
        if self.seen <= SKIP_FRAMES {
            return;
        }
        for (set, stat) in sets.iter().zip(&mut self.stats) {
            if set.is_empty() {
                continue;
            }
            let mut sum = 0.0f64;
            for &o in set {
                let Some(px) = frame.get(o..o + 3) else {
                    continue;
                };
                sum += f64::from(
                    self.decode[usize::from(px[0])]
                        + self.decode[usize::from(px[1])]
                        + self.decode[usize::from(px[2])],
                );
            }
            stat.push(sum / (3 * set.len()) as f64);
        }
    }

    /// The flicker so far (`None` before any frame was counted).
    pub fn flicker(&self) -> Option<Flicker> {
        let sets = self.sets.as_ref()?;
        (self.stats[0].n + self.stats[1].n > 0).then(|| Flicker {
            shadow_pct: self.stats[0].relative_pct(),
            object_pct: self.stats[1].relative_pct(),
            frames: self.stats[0].n.max(self.stats[1].n),
            shadow_pixels: sets[0].len(),
            object_pixels: sets[1].len(),
        })
    }
}

/// The frame's pixels (indices, raster order) by what a gain map does to them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PixelSets {
    /// Influence pixels with every channel's gain below [`SHADOWED_BELOW`].
    pub shadowed: Vec<usize>,
    /// Object pixels.
    pub object: Vec<usize>,
    /// Real surfaces the light reaches unshadowed: influence pixels with every gain at least
    /// 0.99, and the pixels outside the region.
    pub unshadowed: Vec<usize>,
}

/// What a gain map does to one pixel: the rule [`pixel_sets`] and [`watched_pixels`] share.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelClass {
    /// An influence pixel with every channel's gain below [`SHADOWED_BELOW`].
    Shadowed,
    /// An object pixel.
    Object,
    /// Outside the region, or an influence pixel with every gain at least 0.99.
    Unshadowed,
    /// An influence pixel whose gains lie between (or a slot past the map).
    Between,
}

/// The gain levels that bound the classes: `[shadowed below, unshadowed from]`.
fn class_levels() -> [u16; 2] {
    [quantize_gain(SHADOWED_BELOW), quantize_gain(0.99)]
}

/// The class of the pixel whose plan slot is `slot`, with `levels` from [`class_levels`].
fn class_of(slot: u32, map: &GainMap, [below, unit]: [u16; 2]) -> PixelClass {
    if slot == SLOT_NONE {
        PixelClass::Unshadowed
    } else if slot & SLOT_OBJECT != 0 {
        PixelClass::Object
    } else {
        match map.gains.get(3 * slot as usize..3 * slot as usize + 3) {
            Some(g) if g.iter().all(|&l| l < below) => PixelClass::Shadowed,
            Some(g) if g.iter().all(|&l| l >= unit) => PixelClass::Unshadowed,
            _ => PixelClass::Between,
        }
    }
}

/// [`PixelSets`] of `map` (of `plan`'s region).
pub fn pixel_sets(plan: &CompositePlan, map: &GainMap) -> PixelSets {
    let levels = class_levels();
    let mut sets = PixelSets::default();
    for (p, &slot) in plan.pixel_slots().iter().enumerate() {
        match class_of(slot, map, levels) {
            PixelClass::Shadowed => sets.shadowed.push(p),
            PixelClass::Object => sets.object.push(p),
            PixelClass::Unshadowed => sets.unshadowed.push(p),
            PixelClass::Between => {}
        }
    }
    sets
}

/// Every `k`-th element of `v`, `k` the least that leaves at most `cap`.
pub fn strided<T>(v: Vec<T>, cap: usize) -> Vec<T> {
    let k = v.len().div_ceil(cap.max(1)).max(1);
    v.into_iter().step_by(k).collect()
}

/// The shadowed and object pixels of `map` (byte offsets `3·p`), each strided down to `cap`: what
/// [`pixel_sets`] then [`strided`] give, without collecting the sets whole. That took about
/// 200 ms at 3840×2160 (eight million unshadowed pixels pushed, then dropped) on the compositor's
/// thread at the first lit frame, long enough to drop frames; now one pass counts the two sets
/// and a second keeps every `k`-th (`tests/flicker.rs::the_watched_pixels_are_the_strided_sets`).
pub fn watched_pixels(plan: &CompositePlan, map: &GainMap, cap: usize) -> [Vec<usize>; 2] {
    let levels = class_levels();
    // 0: neither (unshadowed, or a gain between); 1: shadowed; 2: the object.
    let class = |slot: u32| -> usize {
        match class_of(slot, map, levels) {
            PixelClass::Shadowed => 1,
            PixelClass::Object => 2,
            PixelClass::Unshadowed | PixelClass::Between => 0,
        }
    };
    let slots = plan.pixel_slots();
    let mut count = [0usize; 3];
    for &slot in &slots {
        count[class(slot)] += 1;
    }
    let step = |n: usize| n.div_ceil(cap.max(1)).max(1);
    let (k, mut seen) = ([0, step(count[1]), step(count[2])], [0usize; 3]);
    let mut sets: [Vec<usize>; 2] = [
        Vec::with_capacity(count[1].div_ceil(k[1])),
        Vec::with_capacity(count[2].div_ceil(k[2])),
    ];
    for (p, &slot) in slots.iter().enumerate() {
        let c = class(slot);
        if c != 0 {
            if seen[c] % k[c] == 0 {
                sets[c - 1].push(3 * p);
            }
            seen[c] += 1;
        }
    }
    sets
}
