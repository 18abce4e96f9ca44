//! Interreflection on a nested dome (`[bake] bounces` with `fine_split`): the cells' frames hold
//! direct light, one bounce source per coarse cell its bounced light
//! ([`relight::bundle::NestedMeta::bounce`]). Checked against the truth renderer's independent path
//! tracer with the same bounce count, and against the flat and direct-only bundles it improves on.

mod common;

use glam::Vec3;
use relight::blend::{BlendSums, reference, tiled};
use relight::bundle::{Bundle, PlaneSet};
use relight::env::CellsEnv;

/// The small demo on 36 coarse cells split 8 × 8 (2304 fine), 2 × 2 strata per fine cell.
fn nested(bounces: u32) -> common::Fixture {
    let f = common::Fixture::small_demo()
        .set("dome.cells", 36)
        .set("bake.strata", 2)
        .add("bake.fine_split", 8);
    if bounces == 0 {
        f
    } else {
        f.add("bake.bounces", bounces)
            .add("bake.bounce_samples", 32)
    }
}

fn pipeline(f: &common::Fixture) -> relight::config::Pipeline {
    relight::config::Pipeline::from_str(&f.text(), std::path::Path::new("nested-bounce.toml"))
        .expect("pipeline")
}

/// The nested one-bounce bundle, the nested direct-only one, the flat one-bounce one on the
/// coarse cells, and the nested one-bounce one with its bounce sources replaced by their basis
/// (`bounce_basis = 0.03`), baked once for the tests that share them.
fn bundles() -> &'static (tempfile::TempDir, [Bundle; 4]) {
    static BUNDLES: std::sync::OnceLock<(tempfile::TempDir, [Bundle; 4])> =
        std::sync::OnceLock::new();
    BUNDLES.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let flat = common::Fixture::small_demo()
            .set("dome.cells", 36)
            .set("bake.strata", 8)
            .add("bake.bounces", 1)
            .add("bake.bounce_samples", 32);
        let b = [
            common::baked(&pipeline(&nested(1)), dir.path(), "nested1.bundle"),
            common::baked(&pipeline(&nested(0)), dir.path(), "nested0.bundle"),
            common::baked(&pipeline(&flat), dir.path(), "flat1.bundle"),
            common::baked(
                &pipeline(&nested(1).add("bake.bounce_basis", 0.03)),
                dir.path(),
                "nested1-basis.bundle",
            ),
        ];
        (dir, b)
    })
}

/// `r` on the fine level blended over every source ([`relight::light::every_source`]).
fn blend_every(b: &Bundle, r: &[Vec3]) -> BlendSums {
    let (w, kept) = relight::light::every_source(b, r);
    let mut sums = BlendSums::default();
    tiled::blend_into(b, &w, &kept, &mut sums);
    sums
}

#[test]
fn the_bundle_has_a_bounce_source_per_coarse_cell_and_blends_as_its_reference() {
    let (_, [b, b0, _, _]) = bundles();
    let nd = b.nested().expect("nested");
    assert_eq!(b.channels(), 3);
    let (nc, nf) = (nd.coarse().len(), nd.fine().len());
    assert_eq!(b.bounce_sources(), Some(nc + nf..2 * nc + nf));
    assert_eq!(b.sources(), 2 * nc + nf);
    assert_eq!(b0.bounce_sources(), None);
    // The cells' frames are white direct light: their three planes share one stored copy, so the
    // bundle stores fewer plane bytes than three times the direct-only bundle's, bounce frames
    // included (measured: 1.15× the direct-only bundle's; without sharing it would be over 3×).
    let stored = |b: &Bundle| -> u64 {
        [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow]
            .iter()
            .map(|s| b.stored_bytes(*s))
            .sum()
    };
    eprintln!(
        "plane bytes: nested one bounce {}, direct only {}",
        stored(b),
        stored(b0)
    );
    assert!(
        stored(b) < 2 * stored(b0),
        "{} vs {}",
        stored(b),
        stored(b0)
    );
    // Shared planes decode as their own: the tiled blend (which reads planes through the table)
    // equals the reference loop over every plane, with a different colour per source.
    let r: Vec<Vec3> = (0..b.sources())
        .map(|i| Vec3::new(1.0 + (i % 7) as f32 * 0.1, 0.8, 0.5 + (i % 3) as f32 * 0.2))
        .collect();
    let kept: Vec<u32> = (0..b.sources() as u32).collect();
    let mut sums = BlendSums::default();
    let read = tiled::blend_into(b, &r, &kept, &mut sums);
    // Every stored value is read once: a source's planes that share their values are blended in
    // one pass (three passes would read the cells' white planes three times).
    assert_eq!(read, stored(b));
    // f32 accumulation over the sources, against the reference's f64: the worst-case rounding of
    // an N-term sum, N·2⁻²⁴ of its size (measured: 1.2e-5 of the largest sum at N = 2376, a
    // third of this).
    let tolerance = b.sources() as f64 * f64::from(f32::EPSILON) / 2.0;
    for (set, got) in [
        (PlaneSet::Object, &sums.object),
        (PlaneSet::Unshadowed, &sums.unshadowed),
        (PlaneSet::Shadow, &sums.shadow),
    ] {
        let want = reference::weighted_sum(b, set, &r);
        let scale = want
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0, f64::max);
        for (g, w) in got.iter().zip(&want) {
            for c in 0..3 {
                assert!(
                    (f64::from(g[c]) - w[c]).abs() <= tolerance * scale,
                    "{set:?}: {g:?} vs {w}"
                );
            }
        }
    }
    // The cells' frames are the direct-only bundle's (the same rays; the bounce pass draws its
    // own), every channel: exactly on the object (the same pixels, so the same tiles and f16
    // scales); on the floor to the f16 rounding of tiles that also hold pixels only the bounces
    // change (2⁻¹⁰ of a plane's largest value, twice the rounding of each).
    for (set, rounding) in [
        (PlaneSet::Object, 0.0),
        (PlaneSet::Unshadowed, 1.0 / 1024.0),
    ] {
        let cells = nc + nf;
        let mut checked = 0;
        for i in (0..cells).step_by(7) {
            let want = by_pixel(b0, set, i);
            let largest = want.values().fold(0.0f32, |m, v| m.max(v.abs()));
            for c in 0..3 {
                let got = by_pixel(b, set, 3 * i + c);
                for (pixel, w) in &want {
                    let g = got[pixel];
                    assert!(
                        (g - w).abs() <= rounding * largest,
                        "{set:?} cell {i} channel {c} pixel {pixel}: {g} vs {w}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "{set:?}: {checked} values compared");
    }
}

/// Plane `plane` of `set`, by pixel index.
fn by_pixel(b: &Bundle, set: PlaneSet, plane: usize) -> std::collections::HashMap<u32, f32> {
    let layout = b.set_layout(set);
    let mut out = std::collections::HashMap::new();
    for (t, tile) in layout.tiles.iter().enumerate() {
        let p = b.plane(set, t, plane);
        for (j, k) in tile.clone().enumerate() {
            out.insert(layout.pixels[k], p.get(j));
        }
    }
    out
}

/// Linearity with interreflection on a nested dome: under light constant over each coarse cell
/// (every child at its parent's radiance) the bundle's blend is the truth renderer's path tracer
/// with one bounce up to the two estimators' noise, as for a flat bundle; without its bounce
/// sources (the direct-only nested bundle) the object misses its bounced light by far more.
#[test]
fn under_coarse_cell_light_it_matches_the_path_traced_truth() {
    let (_, [b1, b0, _, basis]) = bundles();
    let nd = b1.nested().unwrap();
    let coarse: Vec<Vec3> = nd
        .coarse()
        .cells()
        .iter()
        .map(|c| {
            let d = c.centre;
            Vec3::new(1.0 + 0.3 * d.x, 1.0, 1.0 - 0.3 * d.x) * (0.4 + 0.6 * d.z)
        })
        .collect();
    let r: Vec<Vec3> = (0..nd.fine().len() as u32)
        .map(|f| coarse[nd.parent(f) as usize])
        .collect();
    let p = pipeline(&nested(1));
    let env = CellsEnv::new(nd.coarse().clone(), coarse);
    let truth = common::one_bounce_truth(&p, &env, 4096);
    let score = |b: &Bundle| relight::eval::accuracy::accuracy(b, &blend_every(b, &r), &truth);
    let (a0, a1, ab) = (score(b0), score(b1), score(basis));
    eprintln!("nested direct only: {a0:?}\nnested one bounce: {a1:?}\nits bounce basis: {ab:?}");
    // The basis's residual (3 % of the bounce frames, themselves a fifth of the object's light)
    // moves the error against the truth by less than the estimators' noise: within a tenth of the
    // full bundle's error, or 0.2 % of the light.
    for (what, b, f) in [
        ("object", ab.rel_rmse_object, a1.rel_rmse_object),
        ("shadow", ab.rel_rmse_shadow, a1.rel_rmse_shadow),
    ] {
        assert!(b <= f * 1.1 + 0.002, "{what}: basis {b} vs {f}");
    }
    // The bounds of the flat bundle's test (tests/bounce.rs): the object within 5 % (about 2× the
    // estimators' noise at 32 and 64 paths), the direct-only bundle 3× over that.
    assert!(a1.rel_rmse_object < 0.05, "{a1:?}");
    assert!(
        a0.rel_rmse_object > 3.0 * a1.rel_rmse_object,
        "{a0:?} vs {a1:?}"
    );
    assert!(a1.rel_rmse_shadow < a0.rel_rmse_shadow, "{a0:?} vs {a1:?}");
}

/// Under the sun as the live pipeline lights it with `[run] sun`: the cells take the sky without
/// the disk (the probe on the fine level, the default cut of 400 frames) and the disk is a source
/// of its own, its direct light traced, its bounced light from the coarse cells' bounce sources
/// under it ([`relight::sun::SunBounce`]). Against the one-bounce truth, the bounce sources take
/// most of the object's error away (the sunlit floor lights the stool from below) and the shadow
/// stays the disk's own.
#[test]
fn under_the_sun_the_disk_takes_its_bounced_light_from_the_bounce_sources() {
    use relight::env::{ProceduralSky, WithoutDisks};
    use relight::sun::SunFrames;
    let (_, [b1, b0, flat, basis]) = bundles();
    let sky = ProceduralSky::parse("sunny:40:60").unwrap();
    let sun = sky.sun.unwrap();
    let p = pipeline(&nested(1));
    let truth = common::one_bounce_truth(&p, &sky, 16_384);
    let cells = |b: &Bundle| -> BlendSums {
        let fine = relight::light::sampling_dome(b);
        let r = relight::eval::bounces::cell_radiance(&WithoutDisks(&sky), fine);
        if b.nested().is_none() {
            return common::blend_all(b, &r);
        }
        let c = relight::light::choose(
            b,
            &relight::prune::cell_energy(b),
            &relight::cut::fine_variation(b),
            relight::prune::Pruning::None,
            relight::light::CutBudget::default(),
            &r,
        );
        let mut sums = BlendSums::default();
        tiled::blend_into(b, &c.weights, &c.report.kept, &mut sums);
        sums
    };
    let score = |b: &Bundle| {
        let frames = SunFrames::render(&p.camera, &p.scene, b, &sun, 16);
        assert_eq!(frames.bounced.is_some(), b.channels() == 3);
        let mut sums = cells(b);
        frames.add_to(sun.radiance.as_vec3(), &mut sums);
        relight::eval::accuracy::accuracy(b, &sums, &truth)
    };
    let (n1, n0, f1, nb) = (score(b1), score(b0), score(flat), score(basis));
    eprintln!(
        "nested one bounce: {n1:?}\nnested direct only: {n0:?}\nflat one bounce: {f1:?}\n\
         with its bounce basis: {nb:?}"
    );
    // The disk reads the basis frames mixed for the cells under it: as close to the truth as
    // the full bounce sources (the bound of the test above).
    for (what, b, f) in [
        ("object", nb.rel_rmse_object, n1.rel_rmse_object),
        ("shadow", nb.rel_rmse_shadow, n1.rel_rmse_shadow),
    ] {
        assert!(b <= f * 1.1 + 0.002, "{what}: basis {b} vs {f}");
    }
    assert!(
        n1.rel_rmse_object < 0.5 * n0.rel_rmse_object,
        "{n1:?} vs direct {n0:?}"
    );
    assert!(n1.rel_rmse_shadow < 0.02, "{n1:?}");
}

/// `[bake] bounce_basis`: the bounce sources replaced by the fewest frames of their low-rank
/// basis within the residual asked. The cells' planes are stored as they were (shared planes still
/// shared), the mix is orthonormal, the blend of every source under real skies is the full
/// bundle's to within the residual's share of the bounced light, and at full rank it is the full
/// bundle's to the f16 rounding of the re-encoded frames.
#[test]
fn a_bounce_basis_stores_fewer_bounce_frames_within_its_residual() {
    use relight::bundle::PlaneRef;
    use relight::env::ProceduralSky;
    let (dir, [full, _, _, b]) = bundles();
    let nd = full.nested().unwrap();
    let (nc, nf) = (nd.coarse().len(), nd.fine().len());
    let basis = b.bounce_basis().expect("a basis");
    let k = basis.rank as usize;
    eprintln!("rank {k} of {nc}, residual {:.4}", basis.residual);
    assert!(
        basis.residual <= 0.03 && k < nc,
        "rank {k}, residual {}",
        basis.residual
    );
    assert_eq!(b.bounce_sources(), Some(nc + nf..nc + nf + k));
    assert_eq!(b.sources(), nc + nf + k);
    // The cells' planes: the same entries' kinds and scales and the same values, shared where the
    // full bundle shares them.
    let cells = 3 * (nc + nf);
    for set in [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow] {
        for t in 0..b.set_layout(set).tiles.len() {
            for p in 0..cells {
                let (x, y) = (b.plane_ref(set, t, p), full.plane_ref(set, t, p));
                match (x, y) {
                    (PlaneRef::Dense { scale: s1, .. }, PlaneRef::Dense { scale: s2, .. }) => {
                        assert_eq!(s1, s2);
                        let (px, py) = (b.plane(set, t, p), full.plane(set, t, p));
                        let len = b.set_layout(set).tiles[t].len();
                        assert!((0..len).all(|j| px.get(j).to_bits() == py.get(j).to_bits()));
                        if p % 3 != 0 {
                            let shared =
                                |b: &Bundle| b.plane_ref(set, t, p) == b.plane_ref(set, t, p - 1);
                            assert_eq!(shared(b), shared(full), "{set:?} tile {t} plane {p}");
                        }
                    }
                    _ => assert_eq!(x, y, "{set:?} tile {t} plane {p}"),
                }
            }
        }
    }
    // Orthonormal rows (f32: 1e-5).
    for i in 0..k {
        for j in 0..k {
            let d: f32 = (0..nc)
                .map(|p| basis.mix[i * nc + p] * basis.mix[j * nc + p])
                .sum();
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((d - want).abs() < 1e-5, "rows {i}, {j}: {d}");
        }
    }
    // Under real skies: the blends of every source differ by the basis's error on the bounced
    // light alone (the full bundle's blend of its bounce sources).
    let bounced = |b: &Bundle, r: &[Vec3]| -> BlendSums {
        let (w, kept) = relight::light::every_source(b, r);
        let range = b.bounce_sources().unwrap();
        let only: Vec<u32> = kept
            .into_iter()
            .filter(|&s| range.contains(&(s as usize)))
            .collect();
        let mut sums = BlendSums::default();
        tiled::blend_into(b, &w, &only, &mut sums);
        sums
    };
    let rms = |a: &[[f32; 3]], b: Option<&[[f32; 3]]>| -> f64 {
        let n = a.len().max(1) as f64;
        let s: f64 = a
            .iter()
            .enumerate()
            .flat_map(|(i, x)| (0..3).map(move |c| (i, c, x[c])))
            .map(|(i, c, x)| f64::from(x - b.map_or(0.0, |b| b[i][c])).powi(2))
            .sum();
        (s / n).sqrt()
    };
    let fine = relight::light::sampling_dome(full);
    for sky in ["sunny:40:60", "overcast", "room"] {
        let env = ProceduralSky::parse(sky).unwrap();
        let r = relight::eval::bounces::cell_radiance(&env, fine);
        let (x, y) = (blend_every(b, &r), blend_every(full, &r));
        let light = bounced(full, &r);
        let object = rms(&x.object, Some(&y.object)) / rms(&light.object, None);
        let shadow = rms(&x.shadow, Some(&y.shadow)) / rms(&light.shadow, None);
        eprintln!(
            "{sky}: basis error of the bounced light: object {object:.4}, shadow {shadow:.4}"
        );
        // The residual is the frames' relative error over every direction; one sky's blend
        // weighs some directions more (a sun in one cell): 3x the residual.
        assert!(
            object <= 3.0 * f64::from(basis.residual),
            "{sky}: object {object}"
        );
        assert!(
            shadow <= 3.0 * f64::from(basis.residual),
            "{sky}: shadow {shadow}"
        );
    }
    // Full rank: the same blend to the re-encoding's f16 rounding.
    let whole = common::baked(
        &pipeline(&nested(1).add("bake.bounce_basis", 1e-9)),
        dir.path(),
        "nested1-full-rank.bundle",
    );
    assert_eq!(whole.bounce_basis().unwrap().rank as usize, nc);
    let env = ProceduralSky::parse("sunny:40:60").unwrap();
    let r = relight::eval::bounces::cell_radiance(&env, fine);
    let (x, y) = (bounced(&whole, &r), bounced(full, &r));
    let object = rms(&x.object, Some(&y.object)) / rms(&y.object, None);
    eprintln!("full rank: error of the bounced light {object:.2e}");
    // Each basis frame rounds to f16 (2^-11 of its tile's largest value) and so did the frames it
    // was made of: a few 2^-11 of the bounced light.
    assert!(object < 4.0 / 2048.0, "{object}");
}

/// `[bake] bounce_basis` out of its range, or without bounce sources to compress, is refused by
/// name before anything is traced.
#[test]
fn a_bounce_basis_without_bounce_sources_or_out_of_range_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (f, want) in [
        (nested(1).add("bake.bounce_basis", 1.5), "in 0..1"),
        (nested(1).add("bake.bounce_basis", -0.1), "in 0..1"),
        (nested(0).add("bake.bounce_basis", 0.03), "needs bounces"),
        (
            common::Fixture::small_demo()
                .add("bake.bounces", 1)
                .add("bake.bounce_basis", 0.03),
            "fine_split",
        ),
    ] {
        let e = relight::cache::bake_to(&pipeline(&f), &dir.path().join("x.bundle"), &|_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("bounce_basis") && e.contains(want), "{e}");
    }
}

/// A bounce basis in the metadata that does not fit the bundle is refused by name (checksums
/// fixed, so only the reader's checks stand between it and a blend): a rank above the coarse cells,
/// and a rank the mix and the plane count disagree with.
#[test]
fn a_bounce_basis_that_does_not_fit_is_refused() {
    let (dir, [_, _, _, b]) = bundles();
    let good = std::fs::read(b.path()).unwrap();
    let rank = b.bounce_basis().unwrap().rank;
    // Edited in place, two digits for two (the checksums fixed after).
    assert!((10..100).contains(&rank), "a two-digit rank: {rank}");
    let key = format!("\"rank\":{rank}");
    let at = good
        .windows(key.len())
        .position(|w| w == key.as_bytes())
        .expect("the rank in the metadata");
    for (rank, want) in [("99", "rank 99, expected 1..=36"), ("12", "mix of")] {
        let mut bytes = good.clone();
        bytes[at + 7..at + 9].copy_from_slice(rank.as_bytes());
        relight::fuzz::fix_bundle_checksums(&mut bytes);
        let p = dir.path().join("bad-basis.bundle");
        std::fs::write(&p, &bytes).unwrap();
        let e = Bundle::open(&p).unwrap_err().to_string();
        assert!(e.contains("bad-basis.bundle") && e.contains(want), "{e}");
    }
}
