//! Pose recovery against a known pose (`relight bench pose`, `tests/calib_pose.rs`): the demo's
//! camera over a floor with a printed checkerboard laid at the scene's origin, rendered by the
//! truth renderer with the board as an image texture, supersampled 3 × 3 per pixel (a camera
//! integrates over its pixels: a one-ray-per-pixel render would alias the board's edges), blurred,
//! exposed with the stated sensor's noise, and given to [`crate::calib::marker`]: the recovered
//! pose is compared with the one the frame was rendered from.

use crate::calib::marker::{Board, corners::Gray, find_pose};
use crate::config::{Pipeline, TomlEdit};
use crate::demo::DEMO_PIPELINE;
use crate::env::open_environment;
use crate::eval::synth::{PHOTON_NOISE, Sensor, expose_to_srgb8};
use crate::eval::truth::{Quadrature, render_without_object};
use crate::scene::Camera;
use serde::Serialize;
use std::path::Path;

/// One synthetic frame's conditions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseCase {
    /// Side of the board's squares, metres (a 9 × 6 board).
    pub square: f64,
    /// The camera's distance to the board's centre, metres (along the demo's line of sight).
    pub distance: f64,
    /// Sensor noise, multiples of the stated sensor's shot noise (1 % of full scale at full
    /// scale).
    pub noise: f32,
    /// Gaussian blur σ, pixels (defocus, motion).
    pub blur_px: f64,
}

/// What [`recover`] found for a case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseRow {
    /// The conditions.
    #[serde(flatten)]
    pub case: PoseCase,
    /// Corners solved from (0 when the board was not found).
    pub corners: usize,
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
    /// Angle of `R_found · R_trueᵀ`, degrees.
    pub rotation_error_deg: f64,
    /// Distance between the found and the true camera centres, millimetres.
    pub position_error_mm: f64,
    /// Why no pose was found.
    pub error: Option<String>,
}

/// The board the cases use: 9 × 6 squares of `square` metres.
pub fn board(square: f64) -> Board {
    Board {
        cols: 9,
        rows: 6,
        square,
    }
}

/// The demo pipeline at `scale`× its resolution, its camera moved to `distance` from the board's
/// centre along its line of sight, its floor grey with `texture` (the board's image) at the
/// origin, its object out of view.
fn scene_text(scale: f64, distance: f64, texture: &Path, [w, h]: [f64; 2]) -> String {
    let demo = Pipeline::from_str(DEMO_PIPELINE, Path::new("pipelines/demo.toml"))
        .expect("the embedded demo");
    let pos = demo.camera.position;
    let dir = pos.normalize();
    let p = dir * distance;
    let e = || -> Result<TomlEdit, crate::edit::EditError> {
        let mut e = TomlEdit::parse(DEMO_PIPELINE)?
            .set("camera.lens.width", (640.0 * scale) as i64)?
            .set("camera.lens.height", (480.0 * scale) as i64)?
            .set("camera.lens.fx", 540.0 * scale)?
            .set("camera.lens.fy", 540.0 * scale)?
            .set("camera.lens.cx", 321.5 * scale)?
            .set("camera.lens.cy", 239.0 * scale)?
            .set(
                "camera.pose.position",
                toml::Value::Array(p.to_array().iter().map(|v| toml::Value::from(*v)).collect()),
            )?
            .set(
                "camera.pose.look_at",
                toml::Value::Array(vec![0.0.into(), 0.0.into(), 0.0.into()]),
            )?;
        e = e.set(
            "scene.ground.material",
            crate::edit::value(&format!(
                "{{ image = {{ path = {:?}, origin = [{}, {}], size = [{w}, {h}] }} }}",
                texture.display().to_string(),
                -w / 2.0,
                h / 2.0
            )),
        )?;
        e.set(
            "scene.object",
            crate::edit::value(
                "[{ name = \"away\", shape = { sphere = { radius = 0.01 } }, position = [40.0, 40.0, 0.5], material = { albedo = [0.5, 0.5, 0.5] } }]",
            ),
        )
    };
    e().expect("the demo has these keys").text()
}

/// The frame of `case` (the demo's 640 × 480, sRGB bytes) and the camera that took it; the board's texture
/// is written into `dir`.
///
/// # Panics
/// If the embedded demo cannot be edited or the texture not written (a bug, or a full disk).
pub fn render_case(case: &PoseCase, dir: &Path) -> (Vec<u8>, Camera) {
    let board = board(case.square);
    let texture = dir.join(format!("board-{}.png", (case.square * 1000.0).round()));
    if !texture.exists() {
        board
            .image(64)
            .save(&texture)
            .expect("write the board texture");
    }
    render_texture(&texture, board.image_size(), case, dir)
}

/// The frame of `case`'s camera over a floor with the image `texture` of `size` metres laid at
/// the origin (its centre there, its top row towards +y), and the camera that took it.
///
/// # Panics
/// As [`render_case`].
pub fn render_texture(
    texture: &Path,
    size: [f64; 2],
    case: &PoseCase,
    dir: &Path,
) -> (Vec<u8>, Camera) {
    let fine = Pipeline::from_str(
        &scene_text(3.0, case.distance, texture, size),
        &dir.join("fine.toml"),
    )
    .expect("the board scene");
    let plain = Pipeline::from_str(
        &scene_text(1.0, case.distance, texture, size),
        &dir.join("plain.toml"),
    )
    .expect("the board scene");
    let env = open_environment("overcast").expect("a procedural sky");
    let q = Quadrature::new(env.as_ref(), fine.dome.spec().domain, 1024).expect("cells");
    let linear = render_without_object(&fine.camera, &fine.scene, &q);
    // 3 × 3 box down to 640 × 480, then the blur, per channel.
    let (w, h) = (640usize, 480usize);
    let mut down = vec![[0.0f32; 3]; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = [0.0f32; 3];
            for dy in 0..3 {
                for dx in 0..3 {
                    let v = linear[(3 * y + dy) * 3 * w + 3 * x + dx];
                    for c in 0..3 {
                        s[c] += v[c] / 9.0;
                    }
                }
            }
            down[y * w + x] = s;
        }
    }
    if case.blur_px > 0.0 {
        for c in 0..3 {
            let g = Gray {
                width: w,
                height: h,
                v: down.iter().map(|p| p[c]).collect(),
            }
            .smoothed(case.blur_px);
            for (p, v) in down.iter_mut().zip(g.v) {
                p[c] = v;
            }
        }
    }
    let top = down.iter().map(|p| p[1]).fold(0.0f32, f32::max);
    let flat: Vec<f32> = down.iter().flatten().copied().collect();
    let bytes = expose_to_srgb8(
        &flat,
        &Sensor {
            white: 1.1 * top,
            noise: PHOTON_NOISE * case.noise,
            seed: 7,
        },
    );
    (bytes, plain.camera)
}

/// Render `case`, recover the pose, compare with the truth.
pub fn recover(case: &PoseCase, dir: &Path) -> PoseRow {
    let (rgb, camera) = render_case(case, dir);
    let truth_r = camera.to_scene.transpose();
    let mut row = PoseRow {
        case: *case,
        corners: 0,
        rms_px: f64::NAN,
        rotation_error_deg: f64::NAN,
        position_error_mm: f64::NAN,
        error: None,
    };
    match find_pose(&rgb, &camera.lens, &board(case.square)) {
        Ok(p) => {
            let d = p.rotation * truth_r.transpose();
            let cos = ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0);
            row.corners = p.corners;
            row.rms_px = p.rms_px;
            row.rotation_error_deg = cos.acos().to_degrees();
            row.position_error_mm = 1000.0 * (p.camera_position() - camera.position).length();
        }
        Err(e) => row.error = Some(e),
    }
    row
}

/// The cases of `relight bench pose`: two board sizes at two distances, each with no noise,
/// the stated sensor, 4× its noise, and the sensor with a 1-pixel blur.
pub fn cases() -> Vec<PoseCase> {
    let mut out = Vec::new();
    for (square, distance) in [(0.08, 2.45), (0.05, 1.5), (0.04, 1.5), (0.08, 3.5)] {
        for (noise, blur_px) in [(0.0, 0.0), (1.0, 0.0), (4.0, 0.0), (1.0, 1.0)] {
            out.push(PoseCase {
                square,
                distance,
                noise,
                blur_px,
            });
        }
    }
    out
}

/// The demo camera's distance to the scene origin (its pose as the cases move it).
pub fn demo_distance() -> f64 {
    Pipeline::from_str(DEMO_PIPELINE, Path::new("pipelines/demo.toml"))
        .map(|p| p.camera.position.length())
        .unwrap_or(f64::NAN)
}
