//! `relight truth`.

use super::progress;
use relight::config::Pipeline;
use relight::env::open_environment;
use relight::eval::truth::render_truth;
use relight::image_io::{write_exr_layers, write_png};
use std::path::Path;

/// Render the truth images of `pipeline` under `env` to `output`.
pub fn run(pipeline: &Path, env: &str, output: &Path, cells: u32, png: bool) -> anyhow::Result<()> {
    let p = Pipeline::load(pipeline)?;
    let environment = open_environment(env)?;
    super::check::output_file("-o", output)?;
    let (w, h) = p.camera.size();
    let bar = progress::rows("truth", u64::from(h));
    let t = render_truth(
        &p.camera,
        &p.scene,
        environment.as_ref(),
        p.dome.spec().domain,
        cells,
        &|n| bar.set_position(n),
    )?;
    bar.finish_and_clear();
    write_exr_layers(
        output,
        w,
        h,
        &[
            ("with_object", &t.with_object),
            ("without_object", &t.without_object),
        ],
    )?;
    if png {
        write_png(&output.with_extension("png"), w, h, &t.with_object, 1.0)?;
        write_png(
            &output.with_extension("without.png"),
            w,
            h,
            &t.without_object,
            1.0,
        )?;
    }
    eprintln!("wrote {}", output.display());
    Ok(())
}
