//! The probe-to-camera radiometric scale from data (`relight calib radiometry`): on real surfaces
//! the object does not change, the camera's linear value `c` is the light the probe predicts
//! there, `I_s = ρ ⊙ Σ_i r_i Tˢ_i` (the bundle's frames without the object, the probe's weights
//! through the current calibration), times one factor per channel `k` — what the calibration's
//! `scale` still misses (exposure, white balance, the lenses' transmission).
//!
//! Per channel, over every usable pixel of every frame, the least-squares factor of a model
//! relative to the prediction (so that bright and dark pixels weigh alike):
//!
//! ```text
//! k = argmin Σ ((c − k·I)/I)² = Σ (c/I) / n,   residual = √(Σ ((c − k·I)/(k·I))² / n)
//! ```
//!
//! Usable: the camera code in `MIN_CODE..=MAX_CODE` (not in the toe, where 8-bit steps are
//! coarse, nor saturated) and a prediction above zero.

/// Camera codes below this are not used (the sRGB toe: steps of several percent).
pub const MIN_CODE: u8 = 20;

/// Camera codes above this are not used (near saturation).
pub const MAX_CODE: u8 = 245;

/// The fitted factors.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RadiometryFit {
    /// Per channel, the factor from the predicted to the camera's linear values.
    pub factor: [f64; 3],
    /// Per channel, the relative RMS residual of the fit.
    pub residual: [f64; 3],
    /// Samples per channel.
    pub samples: [u64; 3],
}

/// Accumulates `(camera code, prediction)` pairs.
#[derive(Debug, Clone, Default)]
pub struct RadiometryFitter {
    /// Per channel: n, Σ q, Σ q² with q = c/I.
    sums: [(u64, f64, f64); 3],
}

impl RadiometryFitter {
    /// Add one channel's sample: camera code `code`, decoded to `linear`, and the prediction.
    pub fn add(&mut self, channel: usize, code: u8, linear: f32, predicted: f32) {
        let usable =
            (MIN_CODE..=MAX_CODE).contains(&code) && predicted > 0.0 && predicted.is_finite();
        if !usable {
            return;
        }
        let q = f64::from(linear) / f64::from(predicted);
        let s = &mut self.sums[channel];
        *s = (s.0 + 1, s.1 + q, s.2 + q * q);
    }

    /// The fit (`None` when a channel has no sample).
    pub fn fit(&self) -> Option<RadiometryFit> {
        let mut f = RadiometryFit {
            factor: [0.0; 3],
            residual: [0.0; 3],
            samples: [0; 3],
        };
        for (c, &(n, s, s2)) in self.sums.iter().enumerate() {
            if n == 0 {
                return None;
            }
            let k = s / n as f64;
            // Σ ((q − k)/k)² / n = (Σq² − 2kΣq + nk²) / (n k²).
            let r = ((s2 - 2.0 * k * s + n as f64 * k * k) / (n as f64 * k * k)).max(0.0);
            f.factor[c] = k;
            f.residual[c] = r.sqrt();
            f.samples[c] = n;
        }
        Some(f)
    }
}
