//! Probe sampling against the environment's exact cell means, and its extremes.

use glam::Vec3;
use relight::calib::load_probe;
use relight::dome::Dome;
use relight::env::{Environment, ProceduralSky};
use relight::eval::synth::{Sensor, expose_to_srgb8, render_probe};
use relight::probe::{ProbeError, ProbeFrame, ProbeSampler};
use std::path::Path;

fn setup() -> (relight::calib::ProbeCalib, Dome, ProbeSampler) {
    let calib = load_probe(Path::new("calib/demo-probe.toml")).unwrap();
    let dome = Dome::default_hemisphere();
    let sampler = ProbeSampler::new(&calib, &dome);
    (calib, dome, sampler)
}

#[test]
fn weights_are_the_cell_means_of_the_sky() {
    let (calib, dome, sampler) = setup();
    // The probe sees every cell of the hemisphere, and their solid angles add up to 2π.
    let observed = sampler.observed_solid_angle();
    assert!(observed.iter().all(|w| *w > 0.0));
    let total: f64 = observed.iter().sum();
    assert!(
        (total - std::f64::consts::TAU).abs() < 5e-3 * std::f64::consts::TAU,
        "{total}"
    );
    for sky in ["overcast", "sunny:35:120"] {
        let env = ProceduralSky::parse(sky).unwrap();
        let frame = render_probe(&env, &calib, 2);
        let w = sampler
            .sample(&ProbeFrame::Linear {
                width: 512,
                height: 512,
                data: &frame,
            })
            .unwrap();
        let exact = env.cell_means(dome.partition());
        // Compare energies (radiance × solid angle) cell by cell, relative to the brightest cell.
        let max = exact.iter().map(|m| m.y).fold(0.0, f64::max);
        let worst = w
            .radiance
            .iter()
            .zip(&exact)
            .map(|(r, m)| (f64::from(r.y) - m.y).abs() / max)
            .fold(0.0, f64::max);
        // Total energy agrees closely (the sun is splatted exactly into the probe's pixels).
        let e_probe: f64 = w.radiance.iter().map(|r| f64::from(r.y)).sum();
        let e_exact: f64 = exact.iter().map(|m| m.y).sum();
        eprintln!(
            "{sky}: worst cell error {worst:.2e} of the brightest, total {e_probe:.4} vs {e_exact:.4}"
        );
        // Border pixels are split between cells on a 4×4 sub-pixel grid, but a pixel's value is uniform
        // over it: a sun two pixels wide on a border can move up to ~1/8 of a pixel's share of its
        // energy to the wrong side (measured 0.7 % of the brightest cell).
        assert!(worst < 0.02, "{sky}: {worst}");
        assert!(
            (e_probe - e_exact).abs() / e_exact < 5e-3,
            "{sky}: {e_probe} vs {e_exact}"
        );
        assert_eq!(w.invalid_pixels, 0);
        assert!(w.filled.iter().all(|f| !f));
    }
}

#[test]
fn black_saturated_broken_and_wrong_size_probes() {
    let (calib, _dome, sampler) = setup();
    let n = 512 * 512 * 3;
    // All black: every weight is 0, nothing saturated.
    let black = vec![0u8; n];
    let w = sampler
        .sample(&ProbeFrame::Srgb8 {
            width: 512,
            height: 512,
            data: &black,
        })
        .unwrap();
    assert!(w.radiance.iter().all(|r| *r == Vec3::ZERO));
    assert_eq!(w.saturated_cells(), 0);
    // All white: every cell saturated, weights are the lower bound 1 × scale.
    let white = vec![255u8; n];
    let w = sampler
        .sample(&ProbeFrame::Srgb8 {
            width: 512,
            height: 512,
            data: &white,
        })
        .unwrap();
    assert_eq!(w.saturated_cells(), 400);
    assert!(w.saturated.iter().all(|s| (*s - 1.0).abs() < 1e-6));
    assert!(
        w.radiance
            .iter()
            .all(|r| (*r - Vec3::ONE).abs().max_element() < 1e-6)
    );
    // 8-bit with a sun: its cell saturates, the rest does not.
    let env = ProceduralSky::parse("sunny:40:10").unwrap();
    let lin = render_probe(&env, &calib, 1);
    let bytes = expose_to_srgb8(
        &lin,
        &Sensor {
            white: 1.5,
            noise: 0.01,
            seed: 3,
        },
    );
    let w = sampler
        .sample(&ProbeFrame::Srgb8 {
            width: 512,
            height: 512,
            data: &bytes,
        })
        .unwrap();
    assert!(
        w.saturated_cells() >= 1 && w.saturated_cells() < 40,
        "{}",
        w.saturated_cells()
    );
    // NaN and Inf pixels are left out and counted; a cell of only broken pixels is filled from its
    // neighbours; no weight is non-finite.
    let mut broken = render_probe(&ProceduralSky::overcast(), &calib, 1);
    for (i, v) in broken.iter_mut().enumerate() {
        if i % 7 == 0 {
            *v = f32::NAN;
        } else if i % 11 == 0 {
            *v = f32::INFINITY;
        } else if i % 13 == 0 {
            *v = -1.0;
        }
    }
    // The zenith: every pixel within 3° of the centre.
    for y in 240..272usize {
        for x in 240..272usize {
            broken[3 * (y * 512 + x)] = f32::NAN;
        }
    }
    let w = sampler
        .sample(&ProbeFrame::Linear {
            width: 512,
            height: 512,
            data: &broken,
        })
        .unwrap();
    assert!(w.invalid_pixels > 50_000);
    assert!(w.filled[0], "the zenith cell had no valid pixel");
    assert!(w.radiance.iter().all(|r| r.is_finite()));
    assert!(
        w.radiance[0].y > 0.5,
        "filled from its neighbours: {:?}",
        w.radiance[0]
    );
    // Wrong size: a clear error with both sizes.
    let small = vec![0u8; 3 * 256 * 256];
    let e = sampler
        .sample(&ProbeFrame::Srgb8 {
            width: 256,
            height: 256,
            data: &small,
        })
        .unwrap_err();
    assert!(matches!(e, ProbeError::WrongSize { .. }));
    assert!(
        e.to_string().contains("256x256") && e.to_string().contains("512x512"),
        "{e}"
    );
    let e = sampler
        .sample(&ProbeFrame::Srgb8 {
            width: 512,
            height: 512,
            data: &small,
        })
        .unwrap_err();
    assert!(matches!(e, ProbeError::BadBuffer { .. }), "{e}");
}

#[test]
fn a_bracketed_8bit_probe_recovers_the_sun() {
    use relight::eval::synth::bracketed_hdr;
    let (calib, dome, sampler) = setup();
    let env = ProceduralSky::parse("sunny:35:120").unwrap();
    let exact = env.cell_means(dome.partition());
    let sun = (0..400)
        .max_by(|&a, &b| exact[a].y.total_cmp(&exact[b].y))
        .unwrap();
    // White 0.5 is a dim camera exposure (the small demo's is 0.65): the sun's pixels then sit
    // ~2·10⁵ above it, which a 2¹⁶ bracket clipped (13 % of the sun lost).
    for white in [1.5, 0.5] {
        let hdr = bracketed_hdr(&render_probe(&env, &calib, 2), white, 0.004, 7);
        let w = sampler
            .sample(&ProbeFrame::Linear {
                width: 512,
                height: 512,
                data: &hdr,
            })
            .unwrap();
        let got = f64::from(w.radiance[sun].y);
        // 8-bit quantization of the shortest exposure that holds the sun, plus noise: a few %.
        assert!(
            (got - exact[sun].y).abs() / exact[sun].y < 0.03,
            "white {white}: sun cell {got} vs {}",
            exact[sun].y
        );
        let e_probe: f64 = w.radiance.iter().map(|r| f64::from(r.y)).sum();
        let e_exact: f64 = exact.iter().map(|m| m.y).sum();
        assert!(
            (e_probe - e_exact).abs() / e_exact < 0.02,
            "white {white}: {e_probe} vs {e_exact}"
        );
    }
    // A single 8-bit exposure loses it: the sun saturates.
    let one = expose_to_srgb8(
        &render_probe(&env, &calib, 2),
        &Sensor {
            white: 1.5,
            noise: 0.0,
            seed: 0,
        },
    );
    let w1 = sampler
        .sample(&ProbeFrame::Srgb8 {
            width: 512,
            height: 512,
            data: &one,
        })
        .unwrap();
    assert!(f64::from(w1.radiance[sun].y) < 0.1 * exact[sun].y);
    assert!(w1.saturated[sun] > 0.0);
}
