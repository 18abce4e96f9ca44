//! The composite against an independently computed image, and at the extremes.

mod common;

use glam::Vec3;
use relight::blend::{BlendSums, reference::weighted_sum, tiled::blend_into};
use relight::bundle::{Bundle, PlaneSet};
use relight::composite::{CompositeError, Compositor};
use relight::rng::{hash4, unit_pair};
use relight::scene::{linear_to_srgb, srgb_to_linear};

fn setup(dir: &std::path::Path) -> Bundle {
    let p = common::small_demo();
    common::baked(&p, dir, "c.bundle")
}

/// A camera frame with every byte value, 0 and 255 included.
fn camera(w: u32, h: u32) -> Vec<u8> {
    (0..3 * w * h)
        .map(|i| (hash4(4, u64::from(i), 0, 0) % 256) as u8)
        .collect()
}

/// The composite computed independently: f64 sums from the reference blend, the formula written out.
fn expected(b: &Bundle, r: &[Vec3], cam: &[u8]) -> Vec<u8> {
    let mut out = cam.to_vec();
    let enc = |v: f64| (linear_to_srgb(v as f32) * 255.0 + 0.5) as u8;
    let region = b.region();
    let o = weighted_sum(b, PlaneSet::Object, r);
    for (k, &p) in region.object.pixels.iter().enumerate() {
        let a = b.albedo(false, k);
        for c in 0..3 {
            let v = f64::from(a[c]) * o[k][c];
            out[3 * p as usize + c] = if v.is_finite() { enc(v) } else { 0 };
        }
    }
    let s = weighted_sum(b, PlaneSet::Unshadowed, r);
    let d = weighted_sum(b, PlaneSet::Shadow, r);
    for (k, &p) in region.influence.pixels.iter().enumerate() {
        for c in 0..3 {
            let i = 3 * p as usize + c;
            if s[k][c] > 0.0 && s[k][c].is_finite() && d[k][c].is_finite() {
                let ratio = (1.0 - d[k][c] / s[k][c]).clamp(0.0, 1.0);
                if ratio < 1.0 {
                    out[i] = enc(f64::from(srgb_to_linear(f32::from(cam[i]) / 255.0)) * ratio);
                }
            }
        }
    }
    out
}

fn composite(b: &Bundle, r: &[Vec3], cam: &[u8]) -> Vec<u8> {
    let (w, h) = (b.header().width, b.header().height);
    let mut sums = BlendSums::default();
    let kept: Vec<u32> = (0..r.len() as u32).collect();
    blend_into(b, r, &kept, &mut sums);
    let mut out = Vec::new();
    Compositor::default()
        .composite(b, &sums, cam, w, h, &mut out)
        .unwrap();
    out
}

fn assert_close(got: &[u8], want: &[u8], what: &str) {
    // One code value: f32 blend against f64 reference, at a rounding boundary.
    let worst = got
        .iter()
        .zip(want)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap_or(0);
    assert!(worst <= 1, "{what}: differs by {worst} code values");
}

#[test]
fn composite_matches_the_formula_and_keeps_the_rest_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let b = setup(dir.path());
    let (w, h) = (b.header().width, b.header().height);
    let cam = camera(w, h);
    let n = b.dome().len();
    // A sky: uniform light plus one cell 10^5 times brighter (a tiny, bright source).
    let mut r = vec![Vec3::splat(1e-3); n];
    r[57] = Vec3::splat(1e2);
    let out = composite(&b, &r, &cam);
    assert_close(&out, &expected(&b, &r, &cam), "sun 1e5 brighter");
    // Outside the region every byte is the camera's.
    for (i, &c) in b.class_map().iter().enumerate() {
        if c == 0 {
            assert_eq!(out[3 * i..3 * i + 3], cam[3 * i..3 * i + 3], "pixel {i}");
        }
    }
    // Random coloured light.
    let r: Vec<Vec3> = (0..n)
        .map(|i| {
            let (a, c) = unit_pair(hash4(8, i as u64, 0, 0));
            Vec3::new(a as f32, c as f32, 0.5)
        })
        .collect();
    assert_close(
        &composite(&b, &r, &cam),
        &expected(&b, &r, &cam),
        "random light",
    );
    // Camera pixels at 0 stay 0; at 255 they can only get darker.
    let black = vec![0u8; cam.len()];
    assert!(
        composite(&b, &r, &black)
            .iter()
            .zip(b.class_map().iter().flat_map(|c| [*c; 3]))
            .all(|(v, c)| c == 2 || *v == 0)
    );
    let white = vec![255u8; cam.len()];
    let out = composite(&b, &r, &white);
    assert!(
        out.iter()
            .zip(b.class_map().iter().flat_map(|c| [*c; 3]))
            .any(|(v, c)| c == 1 && *v < 255)
    );
}

#[test]
fn black_light_broken_light_and_wrong_frames_have_defined_results() {
    let dir = tempfile::tempdir().unwrap();
    let b = setup(dir.path());
    let (w, h) = (b.header().width, b.header().height);
    let cam = camera(w, h);
    let n = b.dome().len();
    let region = b.region();
    // All-black light: I_s = 0 everywhere, so influence pixels keep the camera's value and the
    // object is black.
    let out = composite(&b, &vec![Vec3::ZERO; n], &cam);
    for &p in &region.influence.pixels {
        let i = 3 * p as usize;
        assert_eq!(out[i..i + 3], cam[i..i + 3]);
    }
    for &p in &region.object.pixels {
        let i = 3 * p as usize;
        assert_eq!(out[i..i + 3], [0, 0, 0]);
    }
    // Broken light, a NaN and an Inf weight: non-finite sums give the defined fallbacks (black
    // object channels, camera values on influence pixels), never garbage.
    let mut r = vec![Vec3::splat(0.1); n];
    r[3] = Vec3::new(f32::NAN, f32::INFINITY, 0.1);
    let out = composite(&b, &r, &cam);
    for &p in &region.object.pixels {
        let i = 3 * p as usize;
        assert_eq!(
            out[i..i + 2],
            [0, 0],
            "non-finite object channels are black"
        );
    }
    // A frame of the wrong size.
    let mut sums = BlendSums::default();
    blend_into(
        &b,
        &vec![Vec3::ONE; n],
        &(0..n as u32).collect::<Vec<_>>(),
        &mut sums,
    );
    let mut o = Vec::new();
    let e = Compositor::default()
        .composite(&b, &sums, &cam[..cam.len() - 3], w, h, &mut o)
        .unwrap_err();
    assert!(matches!(e, CompositeError::WrongSize { .. }));
    let e = Compositor::default()
        .composite(&b, &sums, &cam, w + 1, h, &mut o)
        .unwrap_err();
    assert!(e.to_string().contains(&format!("{w}x{h}")), "{e}");
}

#[test]
fn the_encoder_table_is_exact() {
    let e = relight::composite::Srgb8Encoder::default();
    for i in 0..=2_000_000u32 {
        let v = i as f32 / 2_000_000.0;
        let slow = (linear_to_srgb(v) * 255.0 + 0.5) as u8;
        assert_eq!(e.encode(v), slow, "linear {v}");
    }
    assert_eq!(e.encode(f32::NAN), 0);
    assert_eq!(e.encode(-1.0), 0);
    assert_eq!(e.encode(7.0), 255);
    assert_eq!(e.encode(f32::INFINITY), 255);
}

#[test]
fn a_blend_of_another_bundle_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let b = setup(dir.path());
    let (w, h) = (b.header().width, b.header().height);
    let mut o = Vec::new();
    let e = Compositor::default()
        .composite(&b, &BlendSums::default(), &camera(w, h), w, h, &mut o)
        .unwrap_err();
    assert!(matches!(e, CompositeError::WrongBlend { .. }), "{e}");
}

/// The composite split by rate (issue 12): per lighting update a gain map, per camera frame only
/// `T[level][C]`. Against [`Compositor::composite`], the oracle: every byte within one code value
/// (the log-level gain's bound, `relight::composite` gain docs), outside the region bit for bit,
/// object bytes exact, and few bytes off at all.
#[test]
fn the_gain_map_composite_equals_the_oracle_within_one_code() {
    use relight::composite::{CompositePlan, GainMap};
    let dir = tempfile::tempdir().unwrap();
    let b = setup(dir.path());
    let (w, h) = (b.header().width, b.header().height);
    let n = b.dome().len();
    let plan = CompositePlan::new(&b);
    let region = b.region();
    assert!(plan.runs() < region.object.len() + region.influence.len());
    let mut sun = vec![Vec3::splat(1e-3); n];
    sun[57] = Vec3::splat(1e2);
    let random: Vec<Vec3> = (0..n)
        .map(|i| {
            let (a, c) = unit_pair(hash4(8, i as u64, 0, 0));
            Vec3::new(a as f32, c as f32, 0.5)
        })
        .collect();
    let mut broken = vec![Vec3::splat(0.1); n];
    broken[3] = Vec3::new(f32::NAN, f32::INFINITY, 0.1);
    let skies = [
        ("sun 1e5 brighter", sun),
        ("random light", random),
        ("black", vec![Vec3::ZERO; n]),
        ("broken", broken),
    ];
    let (mut off, mut total) = (0usize, 0usize);
    for compositor in [
        Compositor::default(),
        Compositor::with_shadow_colour([0.8, 1.0, 1.3]),
    ] {
        for (what, r) in &skies {
            let mut sums = BlendSums::default();
            blend_into(&b, r, &(0..n as u32).collect::<Vec<_>>(), &mut sums);
            let mut map = GainMap::default();
            compositor.gain_map(&plan, &b, &sums, &mut map).unwrap();
            for seed in 0..3u64 {
                let cam: Vec<u8> = (0..3 * w * h)
                    .map(|i| (hash4(4, u64::from(i), seed, 0) % 256) as u8)
                    .collect();
                let (mut want, mut got) = (Vec::new(), Vec::new());
                compositor
                    .composite(&b, &sums, &cam, w, h, &mut want)
                    .unwrap();
                compositor.apply(&plan, &map, &cam, w, h, &mut got).unwrap();
                assert_close(&got, &want, what);
                // Serially, and in place on the frame (the pipeline's), the same bytes.
                let mut serial = Vec::new();
                compositor
                    .apply_serial(&plan, &map, &cam, w, h, &mut serial)
                    .unwrap();
                assert!(serial == got, "{what}: serial apply differs");
                let mut frame = cam.clone();
                compositor
                    .apply_in_place(&plan, &map, &mut frame, w, h)
                    .unwrap();
                assert!(frame == got, "{what}: apply in place differs");
                for (i, &c) in b.class_map().iter().enumerate() {
                    if c != 1 {
                        // Outside the region the camera's bytes, on the object the oracle's.
                        assert_eq!(got[3 * i..3 * i + 3], want[3 * i..3 * i + 3], "{what} {i}");
                    }
                }
                off += got.iter().zip(&want).filter(|(a, b)| a != b).count();
                total += 3 * region.influence.len();
            }
        }
    }
    let fraction = off as f64 / total as f64;
    eprintln!(
        "gain map: {off} of {total} influence bytes one code from the oracle ({:.4} %)",
        100.0 * fraction
    );
    // A byte is off only where the exact value lies within the level's 0.26 % of a code
    // threshold: on these frames (every code equally likely) measured 1.63 %, bound 2x that.
    // A gain one level off everywhere (0.51 % too dark) is off about twice as often.
    assert!(fraction < 0.033, "{fraction}");
    // A frame of the wrong size, a map of another bundle.
    let mut o = Vec::new();
    let map = GainMap::default();
    let e = Compositor::default()
        .apply(&plan, &map, &camera(w, h), w, h, &mut o)
        .unwrap_err();
    assert!(matches!(e, CompositeError::WrongBlend { .. }), "{e}");
    let e = Compositor::default()
        .apply(&plan, &map, &camera(w, h)[3..], w, h, &mut o)
        .unwrap_err();
    assert!(e.to_string().contains(&format!("{w}x{h}")), "{e}");
}

/// Gain levels: the level is the nearest on the log scale (against the logarithm in f64), so the
/// relative error is at most half a level's step (the bound the one-code claim rests on); 1 is
/// exact; out-of-range values clamp; NaN keeps the camera's value; the table's level rows are
/// the exact encoder's.
#[test]
fn gains_quantize_to_the_nearest_level() {
    use relight::composite::{
        ApplyTable, GAIN_ONE, LEVELS_PER_OCTAVE, MAX_GAIN, TOP_LEVEL, gain_of_level, quantize_gain,
    };
    let half_step = 2f64.powf(0.5 / f64::from(LEVELS_PER_OCTAVE)) - 1.0;
    let mut worst = 0.0f64;
    for i in 0..=1_000_000u32 {
        // Log-spaced over [2^-13, 4], plus the exact points of the grid.
        let g = (2f64.powf(-13.0 + 15.0 * f64::from(i) / 1e6)) as f32;
        let l = quantize_gain(g);
        let want = (f64::from(GAIN_ONE) + f64::from(g).log2() * f64::from(LEVELS_PER_OCTAVE))
            .round()
            .clamp(0.0, f64::from(TOP_LEVEL));
        // Exactly on a boundary the two roundings may differ by one level.
        assert!(
            (f64::from(l) - want).abs() <= 1.0,
            "{g}: level {l}, nearest {want}"
        );
        if l > 0 {
            let rel = (f64::from(gain_of_level(l)) / f64::from(g) - 1.0).abs();
            worst = worst.max(rel);
        }
    }
    assert!(
        worst <= half_step * 1.0001,
        "worst relative gain error {worst} > {half_step}"
    );
    assert_eq!(quantize_gain(1.0), GAIN_ONE);
    assert_eq!(gain_of_level(GAIN_ONE), 1.0);
    assert_eq!(quantize_gain(0.0), 0);
    assert_eq!(quantize_gain(-3.0), 0);
    assert_eq!(quantize_gain(1e9), TOP_LEVEL);
    assert_eq!(gain_of_level(TOP_LEVEL), MAX_GAIN);
    assert_eq!(quantize_gain(f32::NAN), GAIN_ONE);
    // The table: every entry is the real-valued encoder's value at the level's gain within half a
    // code plus the power arithmetic's error (under 0.03 of a code: `A`'s and `K`'s rounding and
    // the truncation, each below 1/64; 0.035 allowed), so it rounds to the exact encoder's code or
    // its neighbour, in the toes too; level 0 is black; the unit level is the identity.
    let t = ApplyTable::get();
    let (mut worst, mut off, mut total) = (0f64, 0usize, 0usize);
    for l in 0..=TOP_LEVEL {
        for c in 0..=255u8 {
            let v = srgb_to_linear(f32::from(c) / 255.0) * gain_of_level(l);
            let slow = (linear_to_srgb(v.min(1.0)) * 255.0 + 0.5) as u8;
            let real = f64::from(linear_to_srgb(v.min(1.0))) * 255.0;
            let got = t.apply(l, c);
            if l == 0 {
                assert_eq!(got, 0, "level 0 is black");
            }
            if slow < 255 {
                worst = worst.max((f64::from(got) - real).abs());
            }
            off += usize::from(got != slow);
            total += 1;
        }
    }
    eprintln!(
        "table: worst |T − 255·encode| = {worst:.4} codes, {off} of {total} entries ({:.2} %) one off the exact encoder",
        100.0 * off as f64 / total as f64
    );
    assert!(
        worst <= 0.535,
        "table entry {worst} codes from the real value"
    );
    assert!(t.is_identity(GAIN_ONE) && !t.is_identity(0) && !t.is_identity(GAIN_ONE - 3));
    // The stored level (the unit window's shortcut) is the quantized level with identity levels
    // folded into GAIN_ONE, at every float near the window's edges and across the range.
    let slow = |g: f32| {
        let q = quantize_gain(g);
        if t.is_identity(q) { GAIN_ONE } else { q }
    };
    for bits in (0.98f32.to_bits()..1.02f32.to_bits()).step_by(7) {
        let g = f32::from_bits(bits);
        assert_eq!(t.level(g), slow(g), "gain {g}");
    }
    for i in 0..200_000u32 {
        let g = i as f32 * 4.5 / 200_000.0;
        assert_eq!(t.level(g), slow(g), "gain {g}");
    }
}

/// The per-channel lookup as the compositor runs it (where the CPU has AVX2: the power arithmetic
/// with gathers for groups in the toe, and gathers alone) equals the portable
/// one-lookup-at-a-time oracle: every level against every code, at every length's remainder, on
/// random mixes of levels and codes (groups of 16 with and without toe lanes), and levels out of
/// range clamp alike.
#[test]
fn the_vector_lookup_equals_the_portable_one() {
    use relight::composite::{ApplyTable, TOP_LEVEL};
    let t = ApplyTable::get();
    let levels: Vec<u16> = (0..=TOP_LEVEL + 3)
        .flat_map(|l| std::iter::repeat_n(l, 256))
        .collect();
    let bytes: Vec<u8> = (0..levels.len()).map(|i| (i % 256) as u8).collect();
    // Every kernel this CPU has (AVX2 on CI's x86 machines), and the chosen one; the
    // lengths leave every remainder of 16 and 8 and none.
    let kernels = relight::composite::LookupKernel::available();
    let scales: Vec<u16> = levels.iter().map(|&l| t.scale(l)).collect();
    for len in [
        levels.len(),
        levels.len() - 5,
        levels.len() - 13,
        15,
        7,
        1,
        0,
    ] {
        let (camera, levels, scales) = (&bytes[..len], &levels[..len], &scales[..len]);
        let mut slow = vec![0u8; len];
        t.apply_portable(camera, &mut slow, levels);
        for &k in &kernels {
            let mut fast = vec![0u8; len];
            t.apply_with(k, camera, &mut fast, levels, scales);
            assert!(fast == slow, "{} at length {len}", k.name());
        }
        let mut fast = vec![0u8; len];
        t.apply_slice(camera, &mut fast, levels, scales);
        assert!(fast == slow, "the chosen kernel at length {len}");
        for &k in &kernels {
            let mut bytes = camera.to_vec();
            t.apply_in_place_with(k, &mut bytes, levels, scales);
            assert!(bytes == slow, "{} in place at length {len}", k.name());
        }
    }
    // Random levels near and far from 1 and random codes, mostly above the toes: most groups of
    // 16 take the arithmetic, some the gathers.
    let n = 1 << 16;
    let levels: Vec<u16> = (0..n as u64)
        .map(|i| {
            let h = relight::rng::hash4(7, i, 0, 0);
            if h.is_multiple_of(4) {
                (h >> 8) as u16 % (TOP_LEVEL + 3)
            } else {
                relight::composite::GAIN_ONE - 300 + (h >> 8) as u16 % 500
            }
        })
        .collect();
    let camera: Vec<u8> = (0..n as u64)
        .map(|i| {
            let h = relight::rng::hash4(8, i, 0, 0);
            if h.is_multiple_of(64) {
                (h >> 8) as u8 % 11
            } else {
                30 + (h >> 8) as u8 % 226
            }
        })
        .collect();
    let scales: Vec<u16> = levels.iter().map(|&l| t.scale(l)).collect();
    let mut slow = vec![0u8; n];
    t.apply_portable(&camera, &mut slow, &levels);
    for &k in &kernels {
        let mut fast = vec![0u8; n];
        t.apply_with(k, &camera, &mut fast, &levels, &scales);
        assert!(fast == slow, "{} on random levels and codes", k.name());
        let mut bytes = camera.clone();
        t.apply_in_place_with(k, &mut bytes, &levels, &scales);
        assert!(
            bytes == slow,
            "{} in place on random levels and codes",
            k.name()
        );
    }
    eprintln!(
        "kernels: {:?}, chosen {}",
        kernels.iter().map(|k| k.name()).collect::<Vec<_>>(),
        relight::composite::LookupKernel::get().name()
    );
}

/// The gain map's levels as the compositor computes them (AVX2: eight pixels at a time, a group
/// that changes no code at once) equal the portable ratio-then-level, bit for bit: on random sums,
/// on lit stretches near 1, and on every extreme the guard handles (NaN, ±∞, 0, negative and tiny denominators, huge quotients, exact 1), at every
/// remainder of 8.
#[test]
fn the_vector_levels_equal_the_portable_ones() {
    use relight::composite::{LookupKernel, ratio_levels};
    let special = [
        0.0f32,
        -0.0,
        1.0,
        -1.0,
        0.5,
        1e-30,
        1e-31,
        1e-20,
        1e30,
        -1e30,
        f32::MIN_POSITIVE,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        0.999,
        1.001,
        0.2,
    ];
    let n = 5000usize;
    let value = |i: usize, salt: u64| -> f32 {
        let h = hash4(21, i as u64, salt, 0);
        if h.is_multiple_of(5) {
            special[(h / 5 % special.len() as u64) as usize]
        } else {
            let (a, b) = unit_pair(h);
            (a as f32) * 10f32.powi((b * 8.0) as i32 - 4)
        }
    };
    let shadow: Vec<[f32; 3]> = (0..n)
        .map(|i| [0, 1, 2].map(|c| value(3 * i + c, 1)))
        .collect();
    // Mostly plausible shadows (D ≤ S), with the extremes mixed in.
    let unshadowed: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            [0, 1, 2].map(|c| {
                let v = value(3 * i + c, 2);
                if hash4(22, i as u64, c as u64, 0).is_multiple_of(3) {
                    v
                } else {
                    shadow[i][c] * (1.0 + v.abs())
                }
            })
        })
        .collect();
    // A lit stretch: ratios within a few tenths of a percent of 1, where whole groups of eight
    // pixels change no code (the vector path's shortcut) and groups that straddle the identity
    // band's edges (about ±0.44 %) do not.
    let (mut shadow, mut unshadowed) = (shadow, unshadowed);
    for i in 1000..2000 {
        let s = 0.5 + (i % 7) as f32 * 0.1;
        let d = s * (i / 40 % 10) as f32 * 1e-3;
        shadow[i] = [d, d * 0.9, d * 1.1];
        unshadowed[i] = [s; 3];
    }
    // Where each pixel's levels go: a permutation (rows of blocks are written out of order).
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by_key(|&i| hash4(23, u64::from(i), 0, 0));
    {
        // Not a trivial map: many levels, the zero level and one among them.
        let (mut all, mut scales) = (vec![0u16; 3 * n], vec![0u16; 3 * n]);
        ratio_levels(
            LookupKernel::available()[0],
            (&mut all, &mut scales),
            &order,
            &shadow,
            &unshadowed,
        );
        let mut distinct = all.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert!(
            distinct.len() > 500 && all.contains(&0) && all.contains(&relight::composite::GAIN_ONE)
        );
    }
    // Scattered slots (each pixel's own three levels) and consecutive ones (eight pixels' 24
    // levels stored at once).
    let in_order: Vec<u32> = (0..n as u32).collect();
    let table = relight::composite::ApplyTable::get();
    for order in [&order, &in_order] {
        for len in [n, n - 3, 17, 8, 7, 0] {
            let slots: Vec<u32> = order
                .iter()
                .copied()
                .filter(|&i| (i as usize) < len)
                .collect();
            let (mut want, mut want_k) = (vec![0u16; 3 * len], vec![0u16; 3 * len]);
            ratio_levels(
                LookupKernel::available()[0],
                (&mut want, &mut want_k),
                &slots,
                &shadow,
                &unshadowed,
            );
            assert!(
                want.iter().zip(&want_k).all(|(&l, &k)| k == table.scale(l)),
                "portable scales at length {len}"
            );
            for &k in &LookupKernel::available() {
                let (mut got, mut got_k) = (vec![7u16; 3 * len], vec![7u16; 3 * len]);
                ratio_levels(k, (&mut got, &mut got_k), &slots, &shadow, &unshadowed);
                assert!(got == want, "{} at length {len}", k.name());
                assert!(got_k == want_k, "{}: scales at length {len}", k.name());
            }
        }
    }
}

#[test]
fn every_kernel_looks_up_the_scales_of_levels_as_the_table() {
    // Every level, levels above the top one (read as it), at lengths around multiples of eight
    // (the vector body and its tail), against `ApplyTable::scale` one by one.
    use relight::composite::{ApplyTable, LookupKernel};
    let table = ApplyTable::get();
    let levels: Vec<u16> = (0..5000u64)
        .map(|i| match i % 7 {
            0 => u16::MAX - (i % 3) as u16,
            _ => (hash4(41, i, 0, 0) % 2200) as u16,
        })
        .chain(0..=2100)
        .collect();
    for kernel in LookupKernel::available() {
        for len in [0usize, 1, 7, 8, 9, 15, 16, 17, levels.len()] {
            let mut out = vec![0u16; len];
            table.scales_of(kernel, &levels[..len], &mut out);
            for (i, (&k, &l)) in out.iter().zip(&levels).enumerate() {
                assert_eq!(
                    k,
                    table.scale(l),
                    "{}: level {l} at {i} of {len}",
                    kernel.name()
                );
            }
        }
    }
}
