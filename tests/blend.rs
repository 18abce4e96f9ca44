//! The fast blend against the reference on random weights and random kept sets, in f16 and f32; and
//! pruning's reports.

mod common;

use glam::Vec3;
use relight::blend::{BlendSums, reference::weighted_sum, tiled::blend_into};
use relight::bundle::{Bundle, PlaneSet};
use relight::config::Pipeline;
use relight::prune::{Pruning, cell_energy, luminance};
use relight::rng::{hash4, unit_pair};
use std::path::Path;

fn small_bundle(dir: &Path, precision: &str) -> Bundle {
    let text = common::Fixture::small_demo()
        .set("bake.precision", precision)
        .text();
    let p = Pipeline::from_str(&text, Path::new("small.toml")).unwrap();
    common::baked(&p, dir, &format!("{precision}.bundle"))
}

fn random_weights(seed: u64, n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let (a, b) = unit_pair(hash4(seed, i as u64, 1, 0));
            // Heavy-tailed: a few cells much brighter than the rest, like a sky with a sun.
            let s = (8.0 * a).exp() as f32 * 1e-3;
            Vec3::new(s, s * (0.5 + b as f32), s * 0.7)
        })
        .collect()
}

#[test]
fn tiled_blend_matches_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    // f16 twice: from the file's planes, then from their blocked copy (`blend::blocked`, made by
    // `prepare` where the AVX2 kernel runs); f32 has no copy.
    for (precision, blocked) in [("f16", false), ("f16", true), ("f32", false)] {
        let b = small_bundle(dir.path(), precision);
        if blocked {
            relight::blend::blocked::prepare(&b);
            assert_eq!(
                relight::blend::blocked::made_blocked_planes(&b).is_some(),
                relight::blend::kernel::Kernel::get() != relight::blend::kernel::Kernel::Portable,
                "the copy is made where the AVX2 kernel runs"
            );
        }
        let mut sums = BlendSums::default();
        for seed in 0..4u64 {
            let r = random_weights(seed, b.dome().len());
            // Keep all cells, a random half, or a random tenth (fewer kept cells than a tile's
            // non-zero planes: the blend walks the kept list instead), once in reverse order.
            let share = if seed == 3 { 0.1 } else { 0.5 };
            let mut kept: Vec<u32> = (0..b.dome().len() as u32)
                .filter(|&i| seed == 0 || unit_pair(hash4(seed, u64::from(i), 2, 0)).0 < share)
                .collect();
            if seed == 2 {
                kept.reverse();
            }
            let mut masked = vec![Vec3::ZERO; r.len()];
            for &i in &kept {
                masked[i as usize] = r[i as usize];
            }
            blend_into(&b, &r, &kept, &mut sums);
            for (set, fast) in [
                (PlaneSet::Object, &sums.object),
                (PlaneSet::Unshadowed, &sums.unshadowed),
                (PlaneSet::Shadow, &sums.shadow),
            ] {
                let oracle = weighted_sum(&b, set, &masked);
                assert_eq!(oracle.len(), fast.len());
                let scale = oracle
                    .iter()
                    .map(|v| v.max_element())
                    .fold(0.0, f64::max)
                    .max(1e-30);
                for (k, (o, f)) in oracle.iter().zip(fast).enumerate() {
                    for c in 0..3 {
                        // f32 accumulation of ≤ 400 terms vs f64: a few ulps of the largest value.
                        let err = (o[c] - f64::from(f[c])).abs() / scale;
                        assert!(
                            err < 1e-5,
                            "{precision} {set:?} pixel {k} channel {c}: {} vs {}",
                            o[c],
                            f[c]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn pruning_reports_what_it_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let b = small_bundle(dir.path(), "f16");
    let energy = cell_energy(&b);
    let r = random_weights(9, b.dome().len());
    let all = Pruning::None.apply(&r, &energy);
    assert_eq!((all.kept.len(), all.dropped), (400, 0));
    assert_eq!(all.dropped_energy_fraction, 0.0);
    for budget in [0.001, 0.01, 0.05, 0.2] {
        let rep = Pruning::ErrorBudget { max_error: budget }.apply(&r, &energy);
        assert!(rep.dropped_energy_fraction <= budget, "{budget}: {rep:?}");
        // Fewest cells: putting back the weakest kept cell's neighbour in rank would not be needed,
        // i.e. dropping one more kept cell exceeds the budget.
        let fewer = Pruning::Count {
            k: rep.kept.len() - 1,
        }
        .apply(&r, &energy);
        assert!(
            fewer.dropped_energy_fraction > budget,
            "{budget}: {} cells are not the fewest",
            rep.kept.len()
        );
        // The estimate is the real relative L1 error of the blend (all frames are non-negative).
        let mut kept_r = vec![Vec3::ZERO; r.len()];
        for &i in &rep.kept {
            kept_r[i as usize] = r[i as usize];
        }
        let lum = |v: &[glam::DVec3]| v.iter().map(|x| luminance(x.as_vec3()) as f64).sum::<f64>();
        let full = lum(&weighted_sum(&b, PlaneSet::Object, &r))
            + lum(&weighted_sum(&b, PlaneSet::Unshadowed, &r));
        let part = lum(&weighted_sum(&b, PlaneSet::Object, &kept_r))
            + lum(&weighted_sum(&b, PlaneSet::Unshadowed, &kept_r));
        let real = (full - part) / full;
        assert!(
            (real - rep.dropped_energy_fraction).abs() < 1e-4 + 1e-3 * real,
            "{budget}: estimated {} real {real}",
            rep.dropped_energy_fraction
        );
    }
    let rep = Pruning::Threshold {
        absolute: 0.0,
        relative: 0.1,
    }
    .apply(&r, &energy);
    let max = r.iter().map(|c| luminance(*c)).fold(0.0f32, f32::max);
    for (i, c) in r.iter().enumerate() {
        assert_eq!(
            rep.kept.contains(&(i as u32)),
            luminance(*c) >= 0.1 * max,
            "cell {i}"
        );
    }
    assert_eq!(rep.kept.len() + rep.dropped, 400);
}

/// The blocked copy of the planes (`blend::blocked`) summed by the AVX2 kernel gives the same
/// bits as the same kernel on the file's planes, tile by tile, for all three sets, every kept
/// cell or a random half: the copy puts every value of every plane where the kernel reads it
/// (a value in the wrong block, slot or lane changes its pixel's sum by a whole term), and the
/// sum is formed in the same order. On a CPU without AVX2 there is no blocked path to test.
#[test]
fn the_blocked_planes_sum_as_the_files_planes() {
    use relight::blend::blocked::{BlockedPlanes, NO_SLOT};
    use relight::blend::kernel::Kernel;
    use relight::bundle::Plane;
    let Some(fast) = Kernel::avx2() else {
        eprintln!("no AVX2: the blocked path does not run here");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let b = small_bundle(dir.path(), "f16");
    let blocked = BlockedPlanes::new(&b);
    let mut tiles_checked = 0;
    for seed in 0..2u64 {
        let r = random_weights(seed + 10, b.planes());
        for set in [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow] {
            for t in 0..b.set_layout(set).tiles.len() {
                let n = b.set_layout(set).tiles[t].len();
                let tile = blocked.tile(set, t);
                let (mut planes, mut slots, mut weights) = (Vec::new(), Vec::new(), Vec::new());
                for &cell in b.nonzero_cells(set, t) {
                    let keep = seed == 0 || unit_pair(hash4(seed, u64::from(cell), 3, 0)).0 < 0.5;
                    match b.plane(set, t, cell as usize) {
                        Plane::F16(v, sc) if keep => {
                            planes.push(v);
                            slots.push(tile.slot(cell as usize));
                            weights.push((r[cell as usize] * sc).to_array());
                        }
                        Plane::F16(..) => {}
                        _ => assert_eq!(tile.slot(cell as usize), NO_SLOT, "cell {cell}"),
                    }
                }
                let start: Vec<[f32; 3]> = (0..n).map(|j| [j as f32, 1.0, -2.0]).collect();
                let (mut want, mut got) = (start.clone(), start);
                fast.add_f16(&mut want, &planes, &weights);
                fast.add_blocked(&mut got, tile.values, tile.slots, &slots, &weights)
                    .unwrap();
                assert_eq!(got, want, "{set:?} tile {t} seed {seed}");
                tiles_checked += usize::from(!planes.is_empty());
            }
        }
    }
    assert!(tiles_checked > 10, "{tiles_checked} tiles with planes");
    // The portable kernel reads the file's planes.
    assert!(
        Kernel::Portable
            .add_blocked(&mut [], &[], 0, &[], &[])
            .is_none()
    );
}

#[test]
fn every_kernel_matches_the_portable_one() {
    use half::f16;
    use relight::blend::kernel::{BLOCK, Kernel, portable};
    // Lengths around the kernel's blocks (BLOCK pixels, then 8, then single pixels) and a tile's
    // size; plane counts from none to more than a block's registers would hold.
    for n in [
        0usize,
        1,
        7,
        8,
        9,
        BLOCK - 1,
        BLOCK,
        BLOCK + 1,
        BLOCK + 9,
        63,
        2048,
    ] {
        for count in [0usize, 1, 2, 3, 7, 8, 9, 17, 40] {
            let planes: Vec<Vec<f16>> = (0..count)
                .map(|g| {
                    (0..n)
                        .map(|j| {
                            f16::from_f32(
                                unit_pair(hash4(g as u64, j as u64, n as u64, 5)).0 as f32 * 100.0,
                            )
                        })
                        .collect()
                })
                .collect();
            let refs: Vec<&[f16]> = planes.iter().map(|p| p.as_slice()).collect();
            let weights: Vec<[f32; 3]> = (0..count).map(|g| [0.5 + g as f32, 1e-3, 7.0]).collect();
            let start: Vec<[f32; 3]> = (0..n)
                .map(|j| std::array::from_fn(|c| (j * (c + 1)) as f32))
                .collect();
            let mut want = start.clone();
            portable(&mut want, &refs, &weights);
            // Both kernels forced, whatever the process would pick: the portable path through the
            // dispatch must equal the oracle exactly, the AVX2 one (where the CPU has it) within
            // the rounding of the sum.
            let mut forced = start.clone();
            Kernel::Portable.add_f16(&mut forced, &refs, &weights);
            assert_eq!(forced, want, "portable dispatch, n {n} count {count}");
            let Some(fast) = Kernel::avx2() else {
                continue;
            };
            let mut got = start.clone();
            fast.add_f16(&mut got, &refs, &weights);
            for j in 0..n {
                for c in 0..3 {
                    // Each of the count + 1 additions rounds (once with FMA, twice without) by at
                    // most an f32 epsilon of a partial sum, itself at most the sum of the terms'
                    // magnitudes: that bounds the difference (2× for the unfused rounding); a
                    // wrong plane, weight or pixel moves the sum by a whole term, which is
                    // thousands of epsilons of the sum for all but near-zero values.
                    let terms: f32 = (0..count)
                        .map(|g| (weights[g][c] * refs[g][j].to_f32()).abs())
                        .sum::<f32>()
                        + start[j][c].abs();
                    let tol = 2.0 * (count + 1) as f32 * f32::EPSILON * terms;
                    assert!(
                        (got[j][c] - want[j][c]).abs() <= tol,
                        "{fast:?} n {n} count {count} pixel {j} channel {c}: {} vs {}",
                        got[j][c],
                        want[j][c]
                    );
                }
            }
        }
    }
}

#[test]
fn ambient_fill_beats_dropping_and_is_exact_for_uniform_dropped_light() {
    use relight::blend::ambient::AmbientFill;
    let dir = tempfile::tempdir().unwrap();
    let b = small_bundle(dir.path(), "f32");
    let energy = cell_energy(&b);
    let fill = AmbientFill::new(&b);
    let n = b.dome().len();
    let all: Vec<u32> = (0..n as u32).collect();
    let lum_err = |a: &BlendSums, f: &BlendSums| {
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (x, y) in [(&a.object, &f.object), (&a.unshadowed, &f.unshadowed)] {
            for (p, q) in x.iter().zip(y.iter()) {
                for c in 0..3 {
                    num += f64::from(p[c] - q[c]).powi(2);
                    den += f64::from(q[c]).powi(2);
                }
            }
        }
        (num / den).sqrt()
    };
    let (mut full, mut pruned, mut filled) = (
        BlendSums::default(),
        BlendSums::default(),
        BlendSums::default(),
    );
    for seed in 0..5u64 {
        let r = random_weights(seed, n);
        blend_into(&b, &r, &all, &mut full);
        let kept = Pruning::Count { k: 40 }.apply(&r, &energy).kept;
        blend_into(&b, &r, &kept, &mut pruned);
        fill.blend(&b, &r, &energy, &kept, &mut filled);
        let (e_drop, e_fill) = (lum_err(&pruned, &full), lum_err(&filled, &full));
        assert!(
            e_fill < e_drop,
            "seed {seed}: fill {e_fill} vs drop {e_drop}"
        );
    }
    // Dropped cells all at one radiance: the fill is exact (to f32 rounding).
    let mut r = vec![Vec3::splat(0.2); n];
    for i in (0..n).step_by(9) {
        r[i] = Vec3::new(3.0, 2.0, 1.0) * (1.0 + i as f32 / 100.0);
    }
    let kept: Vec<u32> = (0..n as u32).step_by(9).collect();
    blend_into(&b, &r, &all, &mut full);
    fill.blend(&b, &r, &energy, &kept, &mut filled);
    assert!(
        lum_err(&filled, &full) < 1e-5,
        "{}",
        lum_err(&filled, &full)
    );
}
