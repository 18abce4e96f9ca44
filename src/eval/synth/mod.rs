//! The synthetic world: light-probe and camera frames rendered from a continuous environment, with
//! sensor effects (exposure, noise, 8-bit quantization, saturation; bracketed HDR for the probe), for
//! the demo and the tests. Nothing here uses the dome's cells, so comparing the
//! pipeline's output with the truth renderer is not circular.

mod probe;
mod sensor;

pub use probe::{render_probe, render_probe_near};
pub use sensor::{
    BRACKET, FrameNoise, PHOTON_NOISE, READ_NOISE, Sensor, bracketed_hdr, expose_to_srgb8,
};
