//! The gain's quantization: a `u16` *level* on a logarithmic scale, [`LEVELS_PER_OCTAVE`] levels
//! per octave from 2⁻¹³ to [`MAX_GAIN`], plus level 0 for gains below 2⁻¹³ (see `gain.rs` for the
//! error this costs), and the levels of a run of pixels' ratios ([`ratio_levels`]).

/// Levels per octave of gain.
pub const LEVELS_PER_OCTAVE: u32 = 136;

/// Octaves below 1 of the lowest non-zero level (2⁻¹³).
const OCTAVES_BELOW: u32 = 13;

/// Largest gain a [`GainMap`](super::GainMap) holds (larger ones clamp to it).
pub const MAX_GAIN: f32 = 4.0;

/// The level of gain 1.
pub const GAIN_ONE: u16 = (1 + OCTAVES_BELOW * LEVELS_PER_OCTAVE) as u16;

/// The highest level (gain [`MAX_GAIN`]).
pub const TOP_LEVEL: u16 = GAIN_ONE + 2 * LEVELS_PER_OCTAVE as u16;

/// The gain of level `l` (0 for level 0).
pub fn gain_of_level(l: u16) -> f32 {
    if l == 0 {
        return 0.0;
    }
    let octaves = (f64::from(l) - f64::from(GAIN_ONE)) / f64::from(LEVELS_PER_OCTAVE);
    2f64.powf(octaves) as f32
}

/// The level nearest to `g` on the log scale (the boundary between levels `l` and `l + 1` at
/// gain `2^((l + ½ − GAIN_ONE)/136)`), clamped to `0..=TOP_LEVEL`; NaN gives [`GAIN_ONE`], as
/// [`shadow_ratio`](super::shadow_ratio) does. Exact and without a logarithm: within an octave (the float's exponent)
/// the level is the number of boundaries below the mantissa, read from a table by the mantissa's
/// top 12 bits; a bucket (2¹¹ mantissa units) is narrower than the gap between two boundaries
/// (≥ 2²³·ln 2/136/2 ≈ 21000 units), so at most one boundary falls inside it and one comparison
/// finishes the job.
#[inline]
pub fn quantize_gain(g: f32) -> u16 {
    if g.is_nan() {
        return GAIN_ONE;
    }
    if g < f32::MIN_POSITIVE {
        return 0;
    }
    let t = LevelIndex::get();
    let bits = g.min(MAX_GAIN).to_bits();
    let octave = (bits >> 23) as i32 - 127;
    let m = bits & 0x7f_ffff;
    let bucket = (m >> LevelIndex::SHIFT) as usize;
    let within = i32::from(t.below[bucket]) + i32::from(m >= t.boundary[bucket]);
    let l = i32::from(GAIN_ONE) + octave * LEVELS_PER_OCTAVE as i32 + within;
    l.clamp(0, i32::from(TOP_LEVEL)) as u16
}

/// The level boundaries within an octave, by mantissa bucket ([`quantize_gain`]).
pub(super) struct LevelIndex {
    /// Boundaries at or below each bucket's first mantissa.
    pub(super) below: Vec<u16>,
    /// The mantissa of the boundary inside the bucket (`u32::MAX`: none).
    pub(super) boundary: Vec<u32>,
    /// Both in one word per bucket, for a vector quantizer's single gather:
    /// `below << 12 | offset`, the boundary's offset in the bucket's 2¹¹ mantissas (`0x800`, which
    /// no offset reaches, for none).
    pub(super) packed: Vec<u32>,
}

impl LevelIndex {
    pub(super) const SHIFT: u32 = 11;

    pub(super) fn get() -> &'static Self {
        static INDEX: std::sync::OnceLock<LevelIndex> = std::sync::OnceLock::new();
        INDEX.get_or_init(|| {
            let n = LEVELS_PER_OCTAVE;
            // Mantissas (of 2²³) of the boundaries k + ½, k = 0..n-1, within [1, 2).
            let bounds: Vec<u32> = (0..n)
                .map(|k| {
                    let x = 2f64.powf((f64::from(k) + 0.5) / f64::from(n)) - 1.0;
                    (x * f64::from(1u32 << 23)).ceil() as u32
                })
                .collect();
            let buckets = 1usize << (23 - Self::SHIFT);
            let mut below = vec![0u16; buckets];
            let mut boundary = vec![u32::MAX; buckets];
            for (b, (lo, inside)) in below.iter_mut().zip(&mut boundary).enumerate() {
                let start = (b as u32) << Self::SHIFT;
                let end = start + (1 << Self::SHIFT);
                *lo = bounds.iter().filter(|&&x| x <= start).count() as u16;
                if let Some(&x) = bounds.iter().find(|&&x| x > start && x < end) {
                    *inside = x;
                }
            }
            let packed = below
                .iter()
                .zip(&boundary)
                .enumerate()
                .map(|(b, (&lo, &x))| {
                    let offset = if x == u32::MAX {
                        1 << Self::SHIFT
                    } else {
                        x - ((b as u32) << Self::SHIFT)
                    };
                    (u32::from(lo) << 12) | offset
                })
                .collect();
            Self {
                below,
                boundary,
                packed,
            }
        })
    }
}

/// The tables of [`quantize_gain`] (for an upload): per mantissa bucket (its top 12 bits) the
/// level boundaries below it and the boundary inside it (`u32::MAX`: none).
pub fn level_tables() -> (&'static [u16], &'static [u32]) {
    let t = LevelIndex::get();
    (&t.below, &t.boundary)
}
