//! Frames as they move between stages. Buffers are allocated once, by the links' pools.

use std::time::Instant;

/// A camera frame: 8-bit RGB, row-major.
#[derive(Debug, Clone)]
pub struct VideoFrame {
    /// Sequence number from the source.
    pub seq: u64,
    /// Stream timestamp, nanoseconds (recorded time for replays, time since start for live sources).
    pub timestamp_ns: u64,
    /// When the source delivered it (for latency).
    pub captured: Instant,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// `3·width·height` bytes.
    pub data: Vec<u8>,
}

impl VideoFrame {
    /// An empty frame of the given size.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            seq: 0,
            timestamp_ns: 0,
            captured: Instant::now(),
            width,
            height,
            data: vec![0; 3 * width as usize * height as usize],
        }
    }
}

/// Probe pixels: 8-bit sRGB or linear radiance.
#[derive(Debug, Clone, PartialEq)]
pub enum ProbeData {
    /// `3·w·h` bytes.
    Srgb8(Vec<u8>),
    /// `3·w·h` floats.
    Linear(Vec<f32>),
}

/// A light-probe frame.
#[derive(Debug, Clone)]
pub struct ProbeImage {
    /// Sequence number from the source.
    pub seq: u64,
    /// Stream timestamp, nanoseconds.
    pub timestamp_ns: u64,
    /// When the source delivered it.
    pub captured: Instant,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Pixels.
    pub data: ProbeData,
}

impl ProbeImage {
    /// An empty linear probe frame.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            seq: 0,
            timestamp_ns: 0,
            captured: Instant::now(),
            width,
            height,
            data: ProbeData::Linear(vec![0.0; 3 * width as usize * height as usize]),
        }
    }

    /// The frame as the probe sampler reads it.
    pub fn view(&self) -> crate::probe::ProbeFrame<'_> {
        match &self.data {
            ProbeData::Srgb8(d) => crate::probe::ProbeFrame::Srgb8 {
                width: self.width,
                height: self.height,
                data: d,
            },
            ProbeData::Linear(d) => crate::probe::ProbeFrame::Linear {
                width: self.width,
                height: self.height,
                data: d,
            },
        }
    }
}
