//! Lens models: project/unproject round trips (wide angle, image-circle edge, behind the camera) and
//! per-pixel solid angles that add up to the field of view.

use glam::{DVec2, DVec3};
use relight::lens::{Lens, LensKind, LensSpec};
use relight::rng::{hash4, unit_pair};
use std::f64::consts::{PI, TAU};

fn spec(
    model: LensKind,
    w: u32,
    h: u32,
    f: f64,
    distortion: Vec<f64>,
    fov: Option<f64>,
) -> LensSpec {
    LensSpec {
        model,
        opencv: None,
        width: w,
        height: h,
        fx: f,
        fy: f,
        cx: f64::from(w) / 2.0,
        cy: f64::from(h) / 2.0,
        distortion,
        fov_deg: fov,
    }
}

fn lenses() -> Vec<(&'static str, Lens)> {
    vec![
        (
            "pinhole",
            spec(LensKind::Pinhole, 640, 480, 500.0, vec![], None)
                .build()
                .unwrap(),
        ),
        (
            "pinhole-radtan",
            spec(
                LensKind::Pinhole,
                640,
                480,
                540.0,
                vec![-0.06, 0.012, 0.0005, -0.0003, 0.001],
                None,
            )
            .build()
            .unwrap(),
        ),
        (
            "pinhole-rational",
            spec(
                LensKind::Pinhole,
                640,
                480,
                300.0,
                vec![0.2, -0.05, 0.0, 0.0, 0.0, 0.25, -0.02, 0.0],
                None,
            )
            .build()
            .unwrap(),
        ),
        (
            "equidistant",
            spec(LensKind::Equidistant, 512, 512, 162.97, vec![], Some(180.0))
                .build()
                .unwrap(),
        ),
        (
            "equisolid",
            spec(LensKind::Equisolid, 512, 512, 181.0, vec![], Some(180.0))
                .build()
                .unwrap(),
        ),
        (
            "kannala-brandt",
            spec(
                LensKind::KannalaBrandt,
                512,
                512,
                160.0,
                vec![0.012, -0.004, 0.0007, -0.0001],
                Some(190.0),
            )
            .build()
            .unwrap(),
        ),
        (
            "equirect",
            spec(LensKind::Equirectangular, 1024, 512, 0.0, vec![], None)
                .build()
                .unwrap(),
        ),
    ]
}

#[test]
fn pixels_round_trip_through_directions() {
    for (name, lens) in lenses() {
        let mut checked = 0;
        for k in 0..4000u64 {
            let (u, v) = unit_pair(hash4(1, k, 0, 0));
            let px = DVec2::new(u * f64::from(lens.width), v * f64::from(lens.height));
            let Some(d) = lens.unproject(px) else {
                continue;
            };
            assert!((d.length() - 1.0).abs() < 1e-9, "{name}: ray not unit");
            let back = lens
                .project(d)
                .unwrap_or_else(|| panic!("{name}: {px:?} -> {d:?} does not project"));
            let err = if name == "equirect" {
                // Longitude wraps at the image's left/right edge.
                let dx = (back.x - px.x).abs();
                dx.min(f64::from(lens.width) - dx).hypot(back.y - px.y)
            } else {
                (back - px).length()
            };
            assert!(err < 1e-6, "{name}: {px:?} -> {back:?} (error {err} px)");
            checked += 1;
        }
        assert!(checked > 2000, "{name}: only {checked} pixels unprojected");
    }
}

#[test]
fn wide_angles_edges_and_behind_the_camera() {
    let lenses = lenses();
    let get = |n: &str| &lenses.iter().find(|(m, _)| *m == n).unwrap().1;
    // Behind a pinhole camera: nothing projects.
    for n in ["pinhole", "pinhole-radtan"] {
        assert_eq!(get(n).project(DVec3::new(0.1, 0.2, -1.0)), None, "{n}");
        assert_eq!(get(n).project(DVec3::new(0.1, 0.2, 0.0)), None, "{n}");
    }
    // A 180° fisheye: the horizon is the edge of the image circle; below it nothing projects.
    let eq = get("equidistant");
    let edge = eq
        .project(DVec3::new(1.0, 0.0, 0.0))
        .expect("horizon projects");
    assert!((edge.x - (256.0 + 162.97 * PI / 2.0)).abs() < 1e-9);
    assert_eq!(eq.project(DVec3::new(1.0, 0.0, -0.01)), None);
    assert_eq!(
        eq.unproject(DVec2::new(256.0 + 162.97 * PI / 2.0 + 1.0, 256.0)),
        None
    );
    // A 190° Kannala–Brandt lens sees slightly behind itself, and round-trips there.
    let kb = get("kannala-brandt");
    let behind = DVec3::new(0.99, 0.0, -0.05).normalize();
    let px = kb.project(behind).expect("within 95°");
    assert!((kb.unproject(px).unwrap() - behind).length() < 1e-9);
    assert_eq!(kb.project(DVec3::new(0.9, 0.0, -0.5)), None);
    // Wide-angle pinhole with distortion: far off-axis still round-trips.
    let wide = get("pinhole-radtan");
    let d = DVec3::new(0.5, -0.38, 1.0).normalize();
    let px = wide.project(d).unwrap();
    assert!((wide.unproject(px).unwrap() - d).length() < 1e-9);
    // Non-finite directions project nowhere.
    assert_eq!(eq.project(DVec3::new(f64::NAN, 0.0, 1.0)), None);
}

#[test]
fn pixel_solid_angles_add_up() {
    let lenses = lenses();
    let total = |lens: &Lens| {
        let mut s = 0.0;
        for y in 0..lens.height {
            for x in 0..lens.width {
                s += lens.pixel_solid_angle(x, y);
            }
        }
        s
    };
    // 180° fisheyes see the hemisphere: 2π.
    for n in ["equidistant", "equisolid"] {
        let lens = &lenses.iter().find(|(m, _)| *m == n).unwrap().1;
        let s = total(lens);
        assert!((s - TAU).abs() / TAU < 1e-3, "{n}: {s} sr");
    }
    // Equirectangular: the sphere.
    let er = &lenses.iter().find(|(m, _)| *m == "equirect").unwrap().1;
    assert!((total(er) - 2.0 * TAU).abs() < 1e-6);
    // Undistorted pinhole: the rectangular pyramid, Ω = 4 asin(sin α sin β) with α, β the half angles.
    let ph = &lenses.iter().find(|(m, _)| *m == "pinhole").unwrap().1;
    let (a, b) = ((320.0f64 / 500.0).atan(), (240.0f64 / 500.0).atan());
    let expected = 4.0 * (a.sin() * b.sin()).asin();
    assert!((total(ph) - expected).abs() / expected < 1e-9);
}

#[test]
fn bad_lens_descriptions_say_what_is_wrong() {
    let e = spec(
        LensKind::Pinhole,
        640,
        480,
        500.0,
        vec![0.1, 0.2, 0.3],
        None,
    )
    .build()
    .unwrap_err();
    assert!(e.to_string().contains("got 3"), "{e}");
    let e = spec(LensKind::Pinhole, 0, 480, 500.0, vec![], None)
        .build()
        .unwrap_err();
    assert!(e.to_string().contains("0x480"), "{e}");
    let e = spec(LensKind::Equidistant, 512, 512, -1.0, vec![], None)
        .build()
        .unwrap_err();
    assert!(e.to_string().contains("fx=-1"), "{e}");
    let e = spec(LensKind::Equidistant, 512, 512, 160.0, vec![], Some(400.0))
        .build()
        .unwrap_err();
    assert!(e.to_string().contains("400"), "{e}");
}

/// A 360° camera's raw dual-fisheye frame (issue 27): two 190° equidistant lenses back to back,
/// side by side in a 400 × 200 frame, each image circle filling its half. Every direction of the
/// sphere round-trips through the lens that faces it, and the frame's pixels see the whole sphere
/// once: their solid angles add up to 4π (the lenses' overlap counted once).
#[test]
fn a_dual_fisheye_frame_sees_the_sphere_once() {
    let (w, h) = (400u32, 200u32);
    let half_fov = 95f64.to_radians();
    let lens = LensSpec {
        model: LensKind::DualFisheye,
        opencv: None,
        width: w,
        height: h,
        fx: 100.0 / half_fov,
        fy: 100.0 / half_fov,
        cx: 100.0,
        cy: 100.0,
        distortion: vec![],
        fov_deg: Some(190.0),
    }
    .build()
    .unwrap();
    let mut worst = 0.0f64;
    for k in 0..4000u64 {
        let (u, v) = unit_pair(hash4(31, k, 0, 0));
        let z = 2.0 * u - 1.0;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let d = DVec3::new(r * (TAU * v).cos(), r * (TAU * v).sin(), z);
        let px = lens.project(d).expect("every direction is imaged");
        assert!(px.x >= 0.0 && px.x <= f64::from(w) && px.y >= 0.0 && px.y <= f64::from(h));
        assert_eq!(
            px.x < 200.0,
            d.z >= 0.0,
            "the lens that faces it: {d:?} at {px:?}"
        );
        let back = lens.unproject(px).unwrap();
        worst = worst.max((back - d).length());
    }
    // Newton's inverse of θ to 1e-13 rad; measured 1e-15.
    assert!(worst < 1e-9, "{worst}");
    let mut total = 0.0;
    for y in 0..h {
        for x in 0..w {
            total += lens.pixel_solid_angle(x, y);
        }
    }
    // Pixels on each lens's 90° circle, where its hemisphere ends inside the image, are split
    // 8 × 8 as the single fisheyes' rims are: measured 1.3e-3 low over the two circles (the
    // single fisheyes' one rim: within 1e-3); bound 2.5e-3, about 2x.
    assert!(
        (total - 2.0 * TAU).abs() / (2.0 * TAU) < 2.5e-3,
        "{total} sr"
    );
}
