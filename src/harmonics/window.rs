//! Windows against ringing: a band-`B` truncation of a light with a sharp source (the sun in a
//! glossy lobe) rings — `Σ_{l<B}` of a delta has side lobes of alternating sign, which a glossy
//! object shows as bright and dark bands. Scaling each band's coefficients by a window `σ_l`
//! that falls smoothly to 0 at `l = B` trades those bands for a blur (Sloan 2008, "Stupid
//! spherical harmonics (SH) tricks", §4):
//!
//! ```text
//! none:     σ_l = 1
//! hann:     σ_l = (1 + cos(π l / B)) / 2
//! lanczos:  σ_l = sin(π l / B) / (π l / B),   σ_0 = 1
//! ```
//!
//! `σ_0 = 1` in all three, so the light's mean (the object's response to a uniform sky) is kept.

use serde::{Deserialize, Serialize};

/// A window over the bands `l < B`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ShWindow {
    /// No window: the plain truncation (rings on sharp sources).
    #[default]
    None,
    /// Hann: the strongest smoothing of the three.
    Hann,
    /// Lanczos (a sinc): between the two.
    Lanczos,
}

impl ShWindow {
    /// `σ_l` for band `band`.
    pub fn factor(self, l: u32, band: u32) -> f64 {
        let x = std::f64::consts::PI * f64::from(l) / f64::from(band.max(1));
        match self {
            Self::None => 1.0,
            Self::Hann => 0.5 * (1.0 + x.cos()),
            Self::Lanczos if l == 0 => 1.0,
            Self::Lanczos => x.sin() / x,
        }
    }

    /// `σ_l` per harmonic of band `band`, in [`super::sh_index`] order.
    pub fn factors(self, band: u32) -> Vec<f64> {
        (0..band)
            .flat_map(|l| std::iter::repeat_n(self.factor(l, band), 2 * l as usize + 1))
            .collect()
    }

    /// Its name, as written in a pipeline file.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Hann => "hann",
            Self::Lanczos => "lanczos",
        }
    }
}
