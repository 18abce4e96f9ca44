//! Deterministic mutations of a seed input: the case number picks every choice, so case `k` of a kind
//! is the same bytes on every machine and every run.
//!
//! Byte-level: flips, truncation, insertion, duplicated chunks, aligned words overwritten with
//! extreme integers and floats. Text-level (TOML, YAML, JSON): a number replaced by an extreme or
//! non-finite one, a value by one of the wrong type, an unknown key inserted, a line duplicated or
//! dropped.

use crate::rng::mix64;

/// A small deterministic generator (SplitMix64 over [`mix64`]).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// The generator of case `case` of stream `stream`.
    pub fn new(stream: u64, case: u64) -> Self {
        Self(mix64(
            stream ^ mix64(case.wrapping_add(0x9e37_79b9_7f4a_7c15)),
        ))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.0)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// One of `items`.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Integers that break size arithmetic.
const EXTREME_INTS: &[u64] = &[
    0,
    1,
    2,
    0x7f,
    0xff,
    0xffff,
    0x7fff_ffff,
    0xffff_ffff,
    1 << 28,
    1 << 32,
    0x7fff_ffff_ffff_ffff,
    u64::MAX,
];

/// Floats that break numeric code.
const EXTREME_FLOATS: &[f32] = &[
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    -1.0,
    0.0,
    -0.0,
    f32::MIN_POSITIVE,
    1e-40,
    f32::MAX,
    65504.0,
];

/// Numbers as text, for text formats.
const EXTREME_TEXT: &[&str] = &[
    "0",
    "-1",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    ".nan",
    ".inf",
    "NaN",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "18446744073709551616",
    "1e9",
    "0.5",
    "65536",
    "1048577",
];

/// Values of the wrong type, for text formats.
const WRONG_TYPES: &[&str] = &[
    "\"text\"",
    "[1, 2, 3]",
    "{}",
    "true",
    "[]",
    "{ a = 1 }",
    "\"\"",
    "[[1], [2]]",
];

/// A binary input mutated 1–4 times.
pub fn bytes(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        byte_mutation(&mut b, rng);
    }
    b
}

fn byte_mutation(b: &mut Vec<u8>, rng: &mut Rng) {
    let len = b.len();
    match rng.below(8) {
        // Flip one to eight bits.
        0 if len > 0 => {
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(len);
                b[at] ^= 1 << rng.below(8);
            }
        }
        // Truncate.
        1 => b.truncate(rng.below(len + 1)),
        // Insert random bytes.
        2 => {
            let at = rng.below(len + 1);
            let n = 1 + rng.below(64);
            let ins: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            b.splice(at..at, ins);
        }
        // Duplicate a chunk.
        3 if len > 0 => {
            let from = rng.below(len);
            let n = 1 + rng.below((len - from).min(4096));
            let chunk = b[from..from + n].to_vec();
            let at = rng.below(len + 1);
            b.splice(at..at, chunk);
        }
        // An aligned 4-byte word: an extreme integer or float (header fields are u32/f32).
        4 if len >= 4 => {
            let at = rng.below(len / 4) * 4;
            let w = if rng.below(2) == 0 {
                (*rng.pick(EXTREME_INTS) as u32).to_le_bytes()
            } else {
                rng.pick(EXTREME_FLOATS).to_le_bytes()
            };
            b[at..at + 4].copy_from_slice(&w);
        }
        // An aligned 8-byte word: an extreme integer (sizes, offsets, timestamps).
        5 if len >= 8 => {
            let at = rng.below(len / 8) * 8;
            b[at..at + 8].copy_from_slice(&rng.pick(EXTREME_INTS).to_le_bytes());
        }
        // The first bytes (headers are where sizes live): flip a bit among them.
        6 if len > 0 => {
            let at = rng.below(len.min(160));
            b[at] ^= 1 << rng.below(8);
        }
        // A random byte set to a random value.
        _ if len > 0 => {
            let at = rng.below(len);
            b[at] = rng.next_u64() as u8;
        }
        _ => b.push(rng.next_u64() as u8),
    }
}

/// A text input mutated 1–3 times (text-level mostly, sometimes a byte-level change).
pub fn text(seed: &str, rng: &mut Rng) -> Vec<u8> {
    let mut t = seed.to_string();
    for _ in 0..1 + rng.below(3) {
        text_mutation(&mut t, rng);
    }
    if rng.below(8) == 0 {
        return bytes(t.as_bytes(), rng);
    }
    t.into_bytes()
}

/// Byte ranges of number-like tokens in `t`.
fn numbers(t: &str) -> Vec<(usize, usize)> {
    let b = t.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts =
            b[i].is_ascii_digit() || (b[i] == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit));
        let after_word = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if starts && !after_word {
            let s = i;
            i += 1;
            while i < b.len()
                && (b[i].is_ascii_digit() || matches!(b[i], b'.' | b'e' | b'E' | b'+' | b'-'))
            {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of values after `=` or `:` up to the end of the line.
fn values(t: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut at = 0;
    for line in t.split_inclusive('\n') {
        if let Some(k) = line.find(['=', ':']) {
            let end = line.trim_end().len();
            if k + 1 < end {
                out.push((at + k + 1, at + end));
            }
        }
        at += line.len();
    }
    out
}

fn text_mutation(t: &mut String, rng: &mut Rng) {
    match rng.below(7) {
        0 | 1 => {
            let n = numbers(t);
            if !n.is_empty() {
                let (s, e) = *rng.pick(&n);
                let v = *rng.pick(EXTREME_TEXT);
                t.replace_range(s..e, v);
            }
        }
        2 => {
            let v = values(t);
            if !v.is_empty() {
                let (s, e) = *rng.pick(&v);
                t.replace_range(s..e, &format!(" {}", rng.pick(WRONG_TYPES)));
            }
        }
        3 => {
            // An unknown key at the start of a random line.
            let lines: Vec<usize> = std::iter::once(0)
                .chain(t.match_indices('\n').map(|(i, _)| i + 1))
                .filter(|&i| i <= t.len())
                .collect();
            let at = *rng.pick(&lines);
            let key = *rng.pick(&["bogus = 1\n", "bogus: 1\n", "\"bogus\": 1,\n", "[bogus]\n"]);
            t.insert_str(at, key);
        }
        4 => {
            // Duplicate or drop a line.
            let lines: Vec<&str> = t.split_inclusive('\n').collect();
            if !lines.is_empty() {
                let k = rng.below(lines.len());
                let mut out: Vec<&str> = lines.clone();
                if rng.below(2) == 0 {
                    out.insert(k, lines[k]);
                } else {
                    out.remove(k);
                }
                *t = out.concat();
            }
        }
        5 => {
            // Truncate at a character boundary.
            let mut at = rng.below(t.len() + 1);
            while !t.is_char_boundary(at) {
                at -= 1;
            }
            t.truncate(at);
        }
        _ => {
            // A number made huge by appending digits.
            let n = numbers(t);
            if !n.is_empty() {
                let (_, e) = *rng.pick(&n);
                t.insert_str(e, "000000000");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_are_deterministic_and_change_the_input() {
        let seed = "a = 1\nb = [2.5, -3]\nc = \"x\"\n";
        let mut changed = 0;
        for case in 0..200 {
            let x = text(seed, &mut Rng::new(1, case));
            let y = text(seed, &mut Rng::new(1, case));
            assert_eq!(x, y, "case {case}");
            changed += usize::from(x != seed.as_bytes());
        }
        // A few mutations are no-ops (dropping and re-adding nothing); most must change the text.
        assert!(changed > 150, "{changed} of 200 changed");
        assert_eq!(numbers("x1 = 12, y = -3.5e2"), vec![(5, 7), (13, 19)]);
    }
}
