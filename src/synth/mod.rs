//! The synthetic world: light-probe and camera frames rendered from a continuous environment, with
//! sensor effects, for the demo and the tests. Nothing here uses the dome's cells, so comparing the
//! pipeline's output with the truth renderer is not circular.

mod probe;
mod sensor;

pub use probe::render_probe;
pub use sensor::{Sensor, expose_to_srgb8};
