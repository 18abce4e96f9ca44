//! Counter-based random numbers: a value is a pure function of its coordinates (seed, pixel, cell,
//! sample), so parallel work gives the same bytes in any order and on any number of threads.

/// SplitMix64 finalizer: a bijective mix of 64 bits.
#[inline]
pub fn mix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Hash of four coordinates.
#[inline]
pub fn hash4(a: u64, b: u64, c: u64, d: u64) -> u64 {
    mix64(mix64(mix64(mix64(a) ^ b) ^ c) ^ d)
}

/// Two numbers in the open interval (0, 1) from one hash (26 bits each).
#[inline]
pub fn unit_pair(h: u64) -> (f64, f64) {
    const SCALE: f64 = 1.0 / (1u64 << 26) as f64;
    let a = ((h >> 38) as f64 + 0.5) * SCALE;
    let b = (((h >> 12) & ((1 << 26) - 1)) as f64 + 0.5) * SCALE;
    (a, b)
}

/// A standard normal value from a hash (Box–Muller on [`unit_pair`]).
#[inline]
pub fn gaussian(h: u64) -> f64 {
    let (a, b) = unit_pair(h);
    (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
}
