//! The sun (and lamps) as sources of their own (issue 13): found in the probe where the sky has
//! them, traced as disks, and checked against the physics of a disk and the truth renderer.

mod common;

use glam::DVec3;
use relight::calib::{DEMO_PROBE, parse_probe};
use relight::env::{Environment, ProceduralSky, Sun};
use relight::eval::synth::render_probe;
use relight::sun::{SunDetector, SunFrames, SunRule};
use std::path::Path;

fn probe() -> relight::calib::ProbeCalib {
    parse_probe(DEMO_PROBE, Path::new("calib/demo-probe.toml")).unwrap()
}

/// Every disk of a procedural sky is found where it is, as large and as bright as it is; a sky
/// with none, a black frame and a broken one give none.
#[test]
fn suns_and_lamps_are_found_where_they_are() {
    let calib = probe();
    let d = SunDetector::new(&calib, SunRule::default());
    let (mut worst_deg, mut worst_radius, mut worst_power) = (0.0f64, 0.0f64, 0.0f64);
    for name in [
        "sunny:40:60",
        "sunny:15:200",
        "sunny:70:310",
        "room",
        "room:45",
    ] {
        let sky = ProceduralSky::parse(name).unwrap();
        let frame = render_probe(&sky, &calib, 2);
        let (found, rest) = d.detect_all(&frame, 8);
        let disks = sky.disks();
        assert_eq!(found.len(), disks.len(), "{name}");
        for g in &found {
            let t = disks
                .iter()
                .min_by(|a, b| {
                    a.direction
                        .angle_between(g.sun.direction)
                        .total_cmp(&b.direction.angle_between(g.sun.direction))
                })
                .unwrap();
            let off = t.direction.angle_between(g.sun.direction).to_degrees();
            let radius = (g.sun.radius / t.radius - 1.0).abs();
            let power = (g.sun.radiance.y * g.sun.solid_angle() / (t.radiance.y * t.solid_angle())
                - 1.0)
                .abs();
            worst_deg = worst_deg.max(off);
            worst_radius = worst_radius.max(radius);
            worst_power = worst_power.max(power);
            // Measured: 0.015°, 5.2 %, under 0.01 %. Bounds: the centroid to a seventh of a probe
            // pixel (about 0.35° here), the radius (a sun a pixel and a half across) to 3x what
            // was measured, the power to 10 % (what lies within a degree of the disk counts as
            // its: the clear sky's aureole).
            assert!(off < 0.05, "{name}: {off}° off");
            assert!(
                radius < 0.15,
                "{name}: radius {} against {}",
                g.sun.radius,
                t.radius
            );
            assert!(power < 0.1, "{name}: power off by {power}");
        }
        // What is left for the dome has no source in it.
        assert!(d.detect(&rest).is_none(), "{name}: something left");
    }
    eprintln!(
        "worst: direction {worst_deg:.4}°, radius {:.2} %, power {:.2} %",
        100.0 * worst_radius,
        100.0 * worst_power
    );
    let overcast = render_probe(&ProceduralSky::overcast(), &calib, 2);
    assert!(d.detect(&overcast).is_none(), "overcast has no sun");
    let n = overcast.len();
    assert!(d.detect(&vec![0.0; n]).is_none(), "a black frame");
    assert!(d.detect(&vec![f32::NAN; n]).is_none(), "a broken frame");
    // One broken pixel inside the sun does not hide it.
    let sky = ProceduralSky::parse("sunny:40:60").unwrap();
    let mut frame = render_probe(&sky, &calib, 2);
    let g = d.detect(&frame).unwrap();
    let i = g.pixels[0] as usize;
    frame[3 * i] = f32::INFINITY;
    let again = d.detect(&frame).expect("still a sun");
    assert!(
        again
            .sun
            .direction
            .angle_between(g.sun.direction)
            .to_degrees()
            < 0.2
    );
}

/// The disk's transport is physics: nothing above a disk's unoccluded light (`|D| cos θ / π`
/// on the ground), shadow only where light was (`0 ≤ D ≤ Tˢ`), the ground's open pixels at that
/// value, umbra and penumbra present; and against the truth renderer under a sky that holds the
/// disk alone, the same image (its 64 directions against our 256: penumbra steps, bounded).
#[test]
fn a_disks_frames_are_its_transport() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_demo();
    let b = common::baked(&p, dir.path(), "s.bundle");
    let sun = ProceduralSky::parse("sunny:40:60").unwrap().sun.unwrap();
    let f = SunFrames::render(&p.camera, &p.scene, &b, &sun, 16);
    let open = sun.solid_angle() * sun.direction.z / std::f64::consts::PI;
    let (mut umbra, mut penumbra, mut lit) = (0, 0, 0);
    for (&s, &d) in f.unshadowed.iter().zip(&f.shadow) {
        let (s, d) = (f64::from(s), f64::from(d));
        // f32 storage: 1e-6 relative.
        assert!(s <= open * (1.0 + 1e-5) && d >= -1e-9 && d <= s * (1.0 + 1e-6) + 1e-12);
        if (s - open).abs() < 1e-4 * open {
            lit += 1;
        }
        if d > 0.99 * s && s > 0.0 {
            umbra += 1;
        } else if d > 0.01 * s {
            penumbra += 1;
        }
    }
    eprintln!(
        "{lit} open, {umbra} umbra, {penumbra} penumbra of {}",
        f.shadow.len()
    );
    assert!(lit > f.shadow.len() / 4 && umbra > 50 && penumbra > 20);
    assert!(
        f.object
            .iter()
            .all(|&t| f64::from(t) <= sun.solid_angle() / std::f64::consts::PI * 1.00001)
    );
    // Against the truth renderer: a black sky with this disk alone (as a lamp: a sun brings its
    // glow).
    let alone = ProceduralSky {
        name: "sun alone".into(),
        sun: None,
        lamps: vec![Sun {
            radiance: DVec3::splat(1e4),
            ..sun
        }],
        zenith: DVec3::ZERO,
        horizon: DVec3::ZERO,
        overcast: false,
    };
    let truth = relight::eval::truth::render_truth(
        &p.camera,
        &p.scene,
        &alone,
        relight::dome::Domain::UpperHemisphere,
        4096,
        &|_| {},
    )
    .unwrap();
    let mut sums = relight::blend::BlendSums {
        object: vec![[0.0; 3]; f.object.len()],
        unshadowed: vec![[0.0; 3]; f.unshadowed.len()],
        shadow: vec![[0.0; 3]; f.shadow.len()],
    };
    f.add_to(glam::Vec3::splat(1e4), &mut sums);
    let (mut se, mut ss, mut worst) = (0.0f64, 0.0f64, 0.0f64);
    for (k, &px) in b.region().influence.pixels.iter().enumerate() {
        let a = b.albedo(true, k)[1];
        let ours = f64::from(a * (sums.unshadowed[k][1] - sums.shadow[k][1]));
        let want = f64::from(truth.with_object[px as usize][1]);
        se += (ours - want).powi(2);
        ss += want.powi(2);
        worst = worst.max((ours - want).abs() / want.max(1e-9));
        // Fully lit: the same number (f32 sums).
        if sums.shadow[k][1] == 0.0 && want > 0.0 {
            assert!(
                (ours / want - 1.0).abs() < 1e-4,
                "pixel {px}: {ours} against {want}"
            );
        }
    }
    let rel = (se / ss).sqrt();
    eprintln!("against the truth renderer: relative RMSE {rel:.4}, worst pixel {worst:.3}");
    // Measured 0.13 %, bound 7x: penumbra pixels, where 64 directions step by 1/64 and ours
    // by 1/256.
    assert!(rel < 0.01, "{rel}");
}
