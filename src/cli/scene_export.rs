//! `relight scene export`: meshes as OBJ and the camera as JSON, to check registration elsewhere.

use anyhow::Context;
use relight::config::Pipeline;
use relight::scene::{Mesh, cuboid, write_obj};
use serde_json::json;
use std::io::Write;
use std::path::Path;

/// Half size of the exported ground quad when the pipeline's ground is unbounded, metres.
const UNBOUNDED_GROUND_EXPORT: f32 = 5.0;

/// Write `scene.obj` (object, proxies, ground) and `camera.json` into `dir`.
pub fn run(pipeline: &Path, dir: &Path) -> anyhow::Result<()> {
    let p = Pipeline::load(pipeline)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let obj_path = dir.join("scene.obj");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&obj_path)
            .with_context(|| format!("creating {}", obj_path.display()))?,
    );
    writeln!(
        f,
        "# relight scene export of {}; scene frame, z up, metres",
        pipeline.display()
    )?;
    let mut offset = 0;
    for (name, mesh) in [
        ("object", p.scene.object().mesh()),
        ("proxies", p.scene.proxies().mesh()),
    ] {
        if !mesh.triangles.is_empty() {
            write_obj(&mut f, name, mesh, offset)?;
            offset += mesh.positions.len();
        }
    }
    let (height, half) = p.scene.ground();
    let [hx, hy] = half.unwrap_or([UNBOUNDED_GROUND_EXPORT; 2]);
    let mut ground: Mesh = cuboid(glam::Vec3::new(2.0 * hx, 2.0 * hy, 0.0));
    // Keep only the top face of the flat box: a quad at the ground height.
    ground
        .triangles
        .retain(|t| ground.normals[t[0] as usize].z > 0.5);
    for v in &mut ground.positions {
        v.z = height;
    }
    write_obj(&mut f, "ground", &ground, offset)?;
    f.flush()?;
    let c = &p.camera;
    let to_cam = c.to_scene.transpose();
    let t = -(to_cam * c.position);
    let camera = json!({
        "width": c.lens.width,
        "height": c.lens.height,
        "lens": p.file.camera.lens,
        "position": c.position.to_array(),
        "camera_to_scene_columns_right_down_forward": c.to_scene.to_cols_array_2d(),
        "opencv_R_scene_to_camera_rows": to_cam.transpose().to_cols_array_2d(),
        "opencv_t": t.to_array(),
        "convention": "OpenCV camera frame (x right, y down, z forward); scene frame z up, metres",
        "parts": p.scene.names(),
    });
    let cam_path = dir.join("camera.json");
    std::fs::write(&cam_path, serde_json::to_string_pretty(&camera)?)
        .with_context(|| format!("writing {}", cam_path.display()))?;
    eprintln!("wrote {} and {}", obj_path.display(), cam_path.display());
    Ok(())
}
