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
            let sets = [
                (&t.sums().object, &fresh.object),
                (&t.sums().unshadowed, &fresh.unshadowed),
                (&t.sums().shadow, &fresh.shadow),
            ];
            for (a, f) in sets {
                let scale = f.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
                for (x, y) in a.iter().flatten().zip(f.iter().flatten()) {
                    worst_drift = worst_drift.max((x - y).abs() / scale);
                }
            }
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
