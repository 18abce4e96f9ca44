//! Temporal reuse over 10⁵ updates: the incremental blend stays within its drift bound of a fresh
//! blend, and the composite does not change beyond one code value.

mod common;

use glam::Vec3;
use relight::blend::temporal::{TemporalBlend, TemporalSettings};
use relight::blend::{BlendSums, tiled::blend_into};
use relight::composite::Compositor;
use relight::rng::{hash4, unit_pair};

#[test]
fn a_hundred_thousand_updates_stay_within_the_drift_bound() {
    let p = common::small_demo();
    let dir = tempfile::tempdir().unwrap();
    let b = common::baked(&p, dir.path(), "t.bundle");
    let n = b.dome().len();
    let energy = relight::prune::cell_energy(&b);
    let all: Vec<u32> = (0..n as u32).collect();
    let settings = TemporalSettings {
        max_error: 1e-3,
        refresh_every: 256,
    };
    let mut t = TemporalBlend::new(settings);
    // A sky: smooth light plus a bright cell that wanders; every update nudges a few cells.
    let mut r: Vec<Vec3> = (0..n)
        .map(|i| Vec3::splat(0.01 + 0.002 * (i % 7) as f32))
        .collect();
    let mut sun = 100usize;
    r[sun] = Vec3::splat(5.0);
    let (mut cells, mut full) = (0usize, 0usize);
    let mut fresh = BlendSums::default();
    let compositor = Compositor::default();
    let (w, h) = (b.header().width, b.header().height);
    let camera: Vec<u8> = (0..3 * w * h)
        .map(|i| (hash4(1, u64::from(i), 0, 0) % 256) as u8)
        .collect();
    let (mut out_a, mut out_b) = (Vec::new(), Vec::new());
    let mut worst_drift: f32 = 0.0;
    let mut worst_stale: f64 = 0.0;
    let mut worst_diff = 0;
    for k in 0..100_000u64 {
        for j in 0..3 {
            let (u, v) = unit_pair(hash4(k, j, 2, 0));
            let i = (u * n as f64) as usize % n;
            r[i] = (r[i] * (0.9 + 0.2 * v as f32)).max(Vec3::splat(1e-4));
        }
        if k % 1000 == 0 {
            // The sun moves to a neighbour: two large changes.
            r[sun] = Vec3::splat(0.01);
            sun = b.dome().cells()[sun].neighbours[(k / 1000) as usize % 3] as usize;
            r[sun] = Vec3::splat(5.0);
        }
        let u = t.update(&b, &r, &all, &energy);
        // The declared bound holds after every update (f64 sums: 1e-12 of rounding).
        let stale = t.stale_fraction(&r, &all, &energy);
        assert!(
            stale <= settings.max_error + 1e-12,
            "update {k}: stale {stale}"
        );
        worst_stale = worst_stale.max(stale);
        cells += u.cells;
        full += usize::from(u.full);
        if k % 5000 == 4999 {
            // Drift: the incremental sums against a fresh blend of the weights they represent.
            blend_into(&b, t.represented(), &all, &mut fresh);
            worst_drift = worst_drift.max(drift(t.sums(), &fresh));
            // What the compositor shows: temporal blend vs a fresh blend of the true weights.
            blend_into(&b, &r, &all, &mut fresh);
            compositor
                .composite(&b, t.sums(), &camera, w, h, &mut out_a)
                .unwrap();
            compositor
                .composite(&b, &fresh, &camera, w, h, &mut out_b)
                .unwrap();
            let diff = out_a
                .iter()
                .zip(&out_b)
                .map(|(x, y)| x.abs_diff(*y))
                .max()
                .unwrap();
            worst_diff = worst_diff.max(diff);
            assert!(
                diff <= 2,
                "update {k}: the composite moved by {diff} code values"
            );
        }
    }
    let mean_cells = cells as f64 / 1e5;
    eprintln!(
        "10^5 updates: {mean_cells:.2} cells per update on average, {full} full refreshes, worst drift \
         {worst_drift:.2e}, worst stale fraction {worst_stale:.2e}, worst composite change {worst_diff}"
    );
    // f32 drift over at most 256 incremental updates of a few cells each: measured 1.9e-6; 5x that
    // for other CPUs' FMA and summation order. A blend that applied deltas twice or lost them
    // would be off by a whole cell's weight (~1e-2 of the sums).
    assert!(worst_drift < 1e-5, "drift {worst_drift}");
    // Measured 3.06 cells per update (3 nudges, 2 more every 1000th); twice that.
    assert!(mean_cells < 6.0, "{mean_cells}");
    // Only the periodic refreshes (390 and the first blend): no update changed half the cells.
    assert!(full <= 100_000 / 256 + 1, "{full} full blends");
}

/// Temporal reuse over a nested bundle with bounce sources (`[bake] bounces` with `fine_split`:
/// the cut's kept set changes as the sun moves, the bounce sources follow their coarse cells'
/// means, and the cells' white planes share one stored copy, which the incremental blend adds as
/// the full one does): the stale fraction stays within its bound after every update, and the
/// incremental sums within the drift bound of a fresh blend of the weights they represent.
///
/// With the bounce sources' basis too (`[bake] bounce_basis`): its frames and weights are signed,
/// and the bound holds with the frames' L1 energy.
#[test]
fn temporal_reuse_over_a_nested_bounce_bundle() {
    temporal_over_nested_bounce(0.0);
    temporal_over_nested_bounce(0.05);
}

fn temporal_over_nested_bounce(basis: f64) {
    use relight::light::{CutBudget, choose};
    let dir = tempfile::tempdir().unwrap();
    let p = common::nested_bounce(8, 8, basis);
    let b = common::baked(&p, dir.path(), "tb.bundle");
    assert!(b.bounce_sources().is_some());
    assert_eq!(b.bounce_basis().is_some(), basis > 0.0);
    let fine = relight::light::sampling_dome(&b);
    let nf = fine.len();
    let energy = relight::prune::cell_energy(&b);
    let variation = relight::cut::fine_variation(&b);
    let settings = TemporalSettings {
        max_error: 1e-3,
        refresh_every: 256,
    };
    let mut t = TemporalBlend::new(settings);
    let mut r: Vec<Vec3> = (0..nf)
        .map(|i| Vec3::new(0.02, 0.03, 0.05) * (1.0 + 0.1 * (i % 5) as f32))
        .collect();
    let mut sun = 700usize;
    r[sun] = Vec3::splat(40.0);
    let (mut cells, mut full, mut kept_changes) = (0usize, 0usize, 0usize);
    let mut last_kept: Vec<u32> = Vec::new();
    let mut fresh = BlendSums::default();
    let mut worst_drift: f32 = 0.0;
    for k in 0..3000u64 {
        for j in 0..4 {
            let (u, v) = unit_pair(hash4(k, j, 3, 0));
            let i = (u * nf as f64) as usize % nf;
            r[i] = (r[i] * (0.9 + 0.2 * v as f32)).max(Vec3::splat(1e-4));
        }
        if k % 100 == 0 {
            // The sun moves to a neighbour on the fine level: the cut keeps other cells.
            r[sun] = Vec3::splat(0.03);
            sun = fine.cells()[sun].neighbours[(k / 100) as usize % 3] as usize;
            r[sun] = Vec3::splat(40.0);
        }
        let c = choose(
            &b,
            &energy,
            &variation,
            relight::prune::Pruning::None,
            CutBudget::Frames(150),
            &r,
        );
        kept_changes += usize::from(c.report.kept != last_kept);
        last_kept.clone_from(&c.report.kept);
        let u = t.update(&b, &c.weights, &c.report.kept, &energy);
        let stale = t.stale_fraction(&c.weights, &c.report.kept, &energy);
        assert!(
            stale <= settings.max_error + 1e-12,
            "update {k}: stale {stale}"
        );
        cells += u.cells;
        full += usize::from(u.full);
        if k % 500 == 499 {
            // Every source: a cell the cut just dropped may still be represented (its change
            // left stale).
            let all: Vec<u32> = (0..b.sources() as u32).collect();
            blend_into(&b, t.represented(), &all, &mut fresh);
            worst_drift = worst_drift.max(drift(t.sums(), &fresh));
        }
    }
    let mean_cells = cells as f64 / 3000.0;
    eprintln!(
        "nested bounce (basis {basis}): {mean_cells:.1} sources per update, {full} full blends, the kept set \
         changed in {kept_changes} updates, worst drift {worst_drift:.2e}"
    );
    // The sun's moves change what the cut keeps: the check covers a changing kept set.
    assert!(kept_changes >= 20, "{kept_changes}");
    // As for the flat bundle (its measured 1.9e-6, 5x): an alias's plane added twice or not at
    // all would be off by a cell's whole weight.
    assert!(worst_drift < 1e-5, "drift {worst_drift}");
}

/// The incremental sums' largest difference from a fresh blend, per set relative to the fresh
/// set's largest value.
fn drift(sums: &BlendSums, fresh: &BlendSums) -> f32 {
    [
        (&sums.object, &fresh.object),
        (&sums.unshadowed, &fresh.unshadowed),
        (&sums.shadow, &fresh.shadow),
    ]
    .into_iter()
    .map(|(a, f)| {
        let scale = f.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
        a.iter()
            .flatten()
            .zip(f.iter().flatten())
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs() / scale))
    })
    .fold(0.0, f32::max)
}
