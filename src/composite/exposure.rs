//! Following a camera that adjusts itself: its per-channel gain, tracked from the scene the
//! virtual object leaves unshadowed, applied to the object's pixels.
//!
//! A webcam's auto exposure and white balance change the relation between the light and the
//! camera's codes from frame to frame. The real scene in the frame follows (it *is* the camera's
//! image), and so do the shadows (they multiply the frame by a ratio, which no gain changes), but
//! the object's pixels, rendered from the light, do not: the object drifts brighter and darker
//! against its surroundings. Where the object changes nothing (influence pixels whose shadow
//! ratio is within half a percent of 1, [`UNSHADOWED`]), the camera's linear value over the scene
//! model's prediction there — its albedo `ρ` times the blended unshadowed light `Σ rᵢ Sᵢ` — is
//! that gain, per channel:
//!
//! ```text
//! g_c = median over those pixels of decode(camera_c) / (ρ_c (Σ rᵢ Sᵢ)_c)
//! ```
//!
//! over up to [`MAX_REFERENCE`] of them: the mid-tones of the prediction (its 20th to 60th
//! percentile), a set that does not change with the exposure, leaving out codes at black or full
//! scale ([`CODES`]). Each frame's estimate is applied at once (a median of thousands of pixels moves by
//! hundredths of a percent with the sensor's noise); the object's bytes are re-encoded from its
//! linear radiance times `g` when `g` moves by more than [`DEADBAND`]. With a calibrated
//! radiometry `g` is 1 while the camera holds its settings.

use super::{CompositePlan, GainMap, SLOT_NONE, SLOT_OBJECT, Srgb8Encoder};
use crate::blend::BlendSums;
use crate::bundle::Bundle;

/// Influence pixels whose shadow ratio `1 − D/S` is within `1 − UNSHADOWED` of 1 are the
/// unshadowed scene.
pub const UNSHADOWED: f32 = 0.995;

/// Reference pixels at most (evenly spaced over those that qualify).
pub const MAX_REFERENCE: usize = 4096;

/// Reference pixels at least, for an estimate (fewer: the last gain is kept).
pub const MIN_REFERENCE: usize = 64;

/// Camera codes an estimate reads: black and full scale say only that the value is below or
/// above.
pub const CODES: std::ops::RangeInclusive<u8> = 1..=254;

/// The gain moves the object's bytes when it changes by more than this (relative).
pub const DEADBAND: f32 = 0.002;

/// The tracker the compositor keeps: the current lighting's reference pixels and object
/// radiance, the gain, and a copy of the lighting's gain map with the object's bytes scaled.
#[derive(Debug, Clone)]
pub struct ExposureTracker {
    /// Frame pixel of each influence pixel, in the plan's raster order.
    influence_pixels: Vec<u32>,
    /// Frame pixel of each object pixel, raster order.
    object_pixels: Vec<u32>,
    /// `(frame pixel, Σ rᵢ Sᵢ)` of the reference pixels of the current lighting.
    reference: Vec<(u32, [f32; 3])>,
    /// The object's linear radiance per object pixel, raster order.
    object: Vec<[f32; 3]>,
    /// The lighting version the above are of.
    version: u64,
    /// The gain map composited with: the lighting's, its object bytes at [`Self::encoded`].
    map: GainMap,
    /// The gain the map's object bytes hold.
    encoded: [f32; 3],
    /// The last estimate.
    gain: [f32; 3],
    /// Estimates made.
    pub estimates: u64,
    /// The smallest and largest gain estimated (per channel), for the run report.
    pub range: Option<([f32; 3], [f32; 3])>,
    scratch: [Vec<f32>; 3],
    encoder: Srgb8Encoder,
    decode: [f32; 256],
    /// Whether the gain scales the object's bytes ([`ExposureTracker::new`]) or is only measured
    /// ([`ExposureTracker::measuring`]: the probe path's check that the camera still holds its
    /// calibration).
    applies: bool,
    /// Estimates in a row further than [`GAIN_DRIFT`] from 1, up to the last.
    drift_streak: u64,
    /// The longest such run so far.
    pub longest_drift: u64,
    /// The first sustained drift ([`SUSTAINED_DRIFT`] estimates in a row): the estimate it began
    /// at (counting from 0).
    pub drift_since: Option<u64>,
}

/// A measured gain further than this from 1 (relative, any channel) for [`SUSTAINED_DRIFT`]
/// frames in a row says the camera no longer holds the radiometric calibration the probe's light
/// is composited with. A webcam's smallest auto-exposure step is a third of a stop (26 %); a
/// calibrated camera under the fast synthetic day (`tests/exposure.rs`, its sky turning in 2 s)
/// reads 0.94–1.12, the light a probe frame late, but never for long: see [`SUSTAINED_DRIFT`].
pub const GAIN_DRIFT: f32 = 0.1;

/// Frames in a row beyond [`GAIN_DRIFT`] that make a drift: half a second at 30 fps (a light
/// changing faster than the probe's rate reads off for a few frames; an exposure step stays).
pub const SUSTAINED_DRIFT: u64 = 15;

impl ExposureTracker {
    /// A tracker for `plan`'s frames, its gain 1.
    pub fn new(plan: &CompositePlan) -> Self {
        let slots = plan.pixel_slots();
        Self {
            influence_pixels: frame_pixels(&slots, false),
            object_pixels: frame_pixels(&slots, true),
            reference: Vec::new(),
            object: Vec::new(),
            version: 0,
            map: GainMap::default(),
            encoded: [1.0; 3],
            gain: [1.0; 3],
            estimates: 0,
            range: None,
            scratch: Default::default(),
            encoder: Srgb8Encoder::default(),
            decode: crate::color::srgb8_to_linear_table(),
            applies: true,
            drift_streak: 0,
            longest_drift: 0,
            drift_since: None,
        }
    }

    /// A tracker that measures the gain and applies none: the object is composited as the light
    /// says, and the run reports how far the camera has moved from its calibration.
    pub fn measuring(plan: &CompositePlan) -> Self {
        Self {
            applies: false,
            ..Self::new(plan)
        }
    }

    /// Whether the gain scales the object's bytes.
    pub fn applies(&self) -> bool {
        self.applies
    }

    /// The gain last estimated.
    pub fn gain(&self) -> [f32; 3] {
        self.gain
    }

    /// Take a new lighting (`sums` of `bundle`, composited as `map`, update `version`): its
    /// reference pixels and its object's radiance.
    pub fn set_lighting(
        &mut self,
        plan: &CompositePlan,
        bundle: &Bundle,
        sums: &BlendSums,
        map: &GainMap,
        version: u64,
    ) {
        if version == self.version && !self.map.object.is_empty() {
            return;
        }
        self.version = version;
        self.reference = reference_pixels(plan, bundle, sums, &self.influence_pixels);
        self.object = plan
            .object_order()
            .iter()
            .map(|&k| sums.object_at(k as usize, bundle.albedo(false, k as usize)))
            .collect();
        self.map.clone_from(map);
        self.encoded = self.gain;
        self.reencode();
    }

    /// A measuring tracker's new lighting (update `version`): the reference pixels the lighting
    /// stage chose for it ([`reference_pixels`], [`crate::pipeline::Lighting::exposure_reference`]),
    /// so that the compositor's thread does no lighting-rate work.
    pub fn set_reference(&mut self, reference: &[(u32, [f32; 3])], version: u64) {
        if version != self.version {
            self.version = version;
            self.reference.clear();
            self.reference.extend_from_slice(reference);
        }
    }

    /// Estimate the gain from `frame` (RGB8 of the plan's size) and bring the object's bytes to
    /// it; the map to composite this frame with.
    pub fn observe(&mut self, frame: &[u8]) -> &GainMap {
        if self.measure(frame) && self.applies {
            let g = self.gain;
            let moved = (0..3).any(|c| (g[c] / self.encoded[c] - 1.0).abs() > DEADBAND);
            if moved {
                self.encoded = g;
                self.reencode();
            }
        }
        &self.map
    }

    /// Estimate the gain from `frame` (RGB8 of the plan's size); whether there were enough
    /// reference pixels to.
    pub fn measure(&mut self, frame: &[u8]) -> bool {
        if self.reference.len() >= MIN_REFERENCE {
            for s in &mut self.scratch {
                s.clear();
            }
            for &(p, s) in &self.reference {
                let px = &frame[3 * p as usize..3 * p as usize + 3];
                for c in 0..3 {
                    if CODES.contains(&px[c]) {
                        self.scratch[c].push(self.decode[px[c] as usize] / s[c]);
                    }
                }
            }
            let mut g = self.gain;
            for (c, v) in self.scratch.iter_mut().enumerate() {
                if v.len() >= MIN_REFERENCE {
                    let mid = v.len() / 2;
                    let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
                    if m.is_finite() && *m > 0.0 {
                        g[c] = *m;
                    }
                }
            }
            self.gain = g;
            self.count_drift(g);
            self.estimates += 1;
            self.range = Some(match self.range {
                None => (g, g),
                Some((lo, hi)) => (
                    std::array::from_fn(|c| lo[c].min(g[c])),
                    std::array::from_fn(|c| hi[c].max(g[c])),
                ),
            });
            return true;
        }
        false
    }

    /// Whether the camera has held its calibration: no sustained drift so far.
    pub fn holds_calibration(&self) -> bool {
        self.drift_since.is_none()
    }

    /// Count estimate `g` (the one numbered [`Self::estimates`]) towards a drift.
    fn count_drift(&mut self, g: [f32; 3]) {
        if g.iter().all(|v| (v - 1.0).abs() <= GAIN_DRIFT) {
            self.drift_streak = 0;
            return;
        }
        self.drift_streak += 1;
        self.longest_drift = self.longest_drift.max(self.drift_streak);
        if self.drift_streak == SUSTAINED_DRIFT && self.drift_since.is_none() {
            self.drift_since = Some(self.estimates + 1 - SUSTAINED_DRIFT);
        }
    }

    /// The object's bytes: its radiance times the encoded gain.
    fn reencode(&mut self) {
        let g = self.encoded;
        for (b, o) in self.map.object.chunks_exact_mut(3).zip(&self.object) {
            for c in 0..3 {
                let v = g[c] * o[c];
                b[c] = if v.is_finite() {
                    self.encoder.encode(v)
                } else {
                    0
                };
            }
        }
    }

    /// Frame pixels of the object, raster order (what the tests compare).
    pub fn object_pixels(&self) -> &[u32] {
        &self.object_pixels
    }
}

/// Frame pixel of each of `plan`'s influence pixels, in the plan's raster order (what
/// [`reference_pixels`] takes).
pub fn influence_pixels(plan: &CompositePlan) -> Vec<u32> {
    frame_pixels(&plan.pixel_slots(), false)
}

/// Frame pixel of each object pixel (`object`) or influence pixel of `slots`
/// ([`CompositePlan::pixel_slots`]), in the plan's raster order of that kind.
fn frame_pixels(slots: &[u32], object: bool) -> Vec<u32> {
    let mut pixels: Vec<(u32, u32)> = slots
        .iter()
        .enumerate()
        .filter(|(_, s)| **s != SLOT_NONE && (**s & SLOT_OBJECT != 0) == object)
        .map(|(p, &s)| (s & !SLOT_OBJECT, p as u32))
        .collect();
    pixels.sort_unstable();
    pixels.into_iter().map(|x| x.1).collect()
}

/// The reference pixels of lighting `sums` (of `bundle`): `(frame pixel, ρ Σ rᵢ Sᵢ)` of the
/// unshadowed influence pixels (ratio within [`UNSHADOWED`] of 1), the mid-tones of the prediction
/// (its 20th to 60th percentile of luminance), about [`MAX_REFERENCE`] of them spread over the
/// region.
/// `influence` is [`influence_pixels`] of `plan`.
pub fn reference_pixels(
    plan: &CompositePlan,
    bundle: &Bundle,
    sums: &BlendSums,
    influence: &[u32],
) -> Vec<(u32, [f32; 3])> {
    let order = plan.influence_order();
    // Candidates: every `stride`-th influence pixel, about 8× the reference it ends with (a
    // 640×480 frame has 288 000 influence pixels: all of them took 5–9 ms an update).
    let n = order.len().min(influence.len());
    let stride = (n / (8 * MAX_REFERENCE)).max(1);
    let qualifying: Vec<usize> = (0..n)
        .step_by(stride)
        .filter(|&i| {
            let k = order[i] as usize;
            let (s, d) = (sums.unshadowed[k], sums.shadow[k]);
            let ls = crate::color::luminance(glam::Vec3::from(s));
            let ld = crate::color::luminance(glam::Vec3::from(d));
            // The shadow ratio 1 − D/S within [`UNSHADOWED`] of 1 (D the light the object
            // takes away, negative where it adds some).
            ls > 0.0 && ld.abs() <= (1.0 - UNSHADOWED) * ls && s.iter().all(|v| *v > 0.0)
        })
        .collect();
    // Their predicted camera values, the mid-tones kept (the 20th to 60th percentile of
    // luminance): the set then does not depend on the camera's exposure, which would clip the
    // bright ones or bury the dark ones, and a set that changed with the exposure would
    // change the median by the model's mismatch between bright and dark parts of the scene.
    let mut predicted: Vec<(f32, u32, [f32; 3])> = qualifying
        .iter()
        .map(|&i| {
            let k = order[i] as usize;
            let (s, a) = (sums.unshadowed[k], bundle.albedo(true, k));
            let v = [a[0] * s[0], a[1] * s[1], a[2] * s[2]];
            (
                crate::color::luminance(glam::Vec3::from(v)),
                influence[i],
                v,
            )
        })
        .filter(|(_, _, v)| v.iter().all(|x| *x > 0.0 && x.is_finite()))
        .collect();
    // The band by two selections, not a sort (linear time: this runs at every lighting update),
    // and its pixels thinned by a hash of their index, not their order (which the selections
    // leave arbitrary): a fixed, evenly spread subset.
    let n = predicted.len();
    let (lo, hi) = (n * 2 / 10, n * 6 / 10);
    if hi > lo {
        predicted.select_nth_unstable_by(lo, |a, b| a.0.total_cmp(&b.0));
        predicted[lo..].select_nth_unstable_by(hi - lo, |a, b| a.0.total_cmp(&b.0));
    }
    let band = &predicted[lo..hi];
    let step = band.len().div_ceil(MAX_REFERENCE).max(1) as u64;
    let mut reference: Vec<(u32, [f32; 3])> = band
        .iter()
        .filter(|r| crate::rng::mix64(u64::from(r.1) ^ 0x6a1e_5eed).is_multiple_of(step))
        .map(|r| (r.1, r.2))
        .collect();
    // In raster order: the camera frame is read in one pass.
    reference.sort_unstable_by_key(|r| r.0);
    reference
}
