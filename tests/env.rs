//! Environments: a lat-long EXR reads back where it was written, and its energy is kept on a grid.

use glam::DVec3;
use relight::dome::{Domain, Dome, DomeSpec};
use relight::env::{Environment, LatLongEnv, MixedSky, ProceduralSky};
use relight::image_io::write_exr_layers;

#[test]
fn a_latlong_exr_reads_back_in_the_documented_orientation() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (64usize, 32usize);
    // Dim sky, one bright texel at the image centre row/column: elevation ~0, azimuth 0 (+x).
    let mut px = vec![[0.1f32, 0.2, 0.3]; w * h];
    px[(h / 2) * w + w / 2] = [500.0, 400.0, 300.0];
    // A NaN texel reads as 0 rather than poisoning the environment.
    px[3] = [f32::NAN, 1.0, 1.0];
    let path = dir.path().join("env.exr");
    write_exr_layers(&path, w as u32, h as u32, &[("rgb", &px)]).unwrap();
    let env = LatLongEnv::open(&path).unwrap();
    // The bright texel spans elevation [-5.6°, 0°] and azimuth [-5.6°, 0°] (u = W/2 → φ = 0 going
    // clockwise): its centre direction is slightly below the horizon, slightly to −y.
    let d = DVec3::new(1.0, -0.049, -0.049).normalize();
    assert_eq!(env.radiance(d), DVec3::new(500.0, 400.0, 300.0));
    assert_eq!(
        env.radiance(DVec3::Z),
        DVec3::new(0.1, 0.2, 0.3).as_vec3().as_dvec3()
    );
    // Rotating by 90° moves it to +y.
    let turned = LatLongEnv::open(&path).unwrap().rotated(90.0);
    assert_eq!(
        turned
            .radiance(DVec3::new(0.049, 1.0, -0.049).normalize())
            .x,
        500.0
    );
    // Not 2:1: a clear error naming the file.
    let bad = dir.path().join("square.exr");
    write_exr_layers(&bad, 8, 8, &[("rgb", &vec![[1.0f32; 3]; 64])]).unwrap();
    let e = LatLongEnv::open(&bad).unwrap_err().to_string();
    assert!(e.contains("square.exr") && e.contains("8x8"), "{e}");
}

#[test]
fn cell_means_keep_the_energy_of_small_suns() {
    let grid = Dome::new(DomeSpec {
        cells: 4096,
        domain: Domain::Sphere,
    })
    .unwrap();
    for env in [
        ProceduralSky::parse("sunny:30:20").unwrap(),
        ProceduralSky::overcast(),
        ProceduralSky::parse("room:40").unwrap(),
    ] {
        let means = env.cell_means(grid.partition());
        let area = grid.partition().cell_solid_angle();
        let energy: f64 = means.iter().map(|m| m.y * area).sum();
        // Independent: the sun's energy in closed form plus the sky by fine quadrature.
        let fine = Dome::new(DomeSpec {
            cells: 1 << 16,
            domain: Domain::Sphere,
        })
        .unwrap();
        let fa = fine.partition().cell_solid_angle();
        let sky: f64 = fine
            .cells()
            .iter()
            .map(|c| env.radiance_without_disks(c.bounds.centre()).y * fa)
            .sum();
        let sun: f64 = env
            .disks()
            .iter()
            .map(|s| s.radiance.y * s.solid_angle())
            .sum();
        let expected = sky + sun;
        assert!(
            (energy - expected).abs() / expected < 2e-3,
            "{}: {energy} vs {expected}",
            env.name
        );
    }
    // The day's sky changes: overcast at the end, with no sun left.
    assert!(MixedSky::day(0.1).disks()[0].radiance.y > 1e3);
    assert_eq!(MixedSky::day(1.0).segment(), "overcast");
    assert!(MixedSky::day(1.0).disks()[0].radiance.y == 0.0);
}
