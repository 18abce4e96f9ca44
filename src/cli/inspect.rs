//! `relight inspect`.

use relight::bundle::{Bundle, describe};
use std::path::Path;

/// Print the bundle's description.
pub fn run(path: &Path) -> anyhow::Result<()> {
    let b = Bundle::open(path)?;
    println!("{}", serde_json::to_string_pretty(&describe(&b))?);
    Ok(())
}
