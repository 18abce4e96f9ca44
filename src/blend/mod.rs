//! Blending reference frames with light weights: `I_o = Σ r_i O_i`, `I_s = Σ r_i S_i`.
//!
//! [`reference`](mod@reference) is the plain loop, the oracle every fast path is tested against; [`tiled`] is the
//! CPU fast path.

use glam::Vec3;

pub mod ambient;
pub mod blocked;
pub mod kernel;
pub mod reference;
pub mod temporal;
pub mod tiled;

/// Weighted sums of transport (albedo not applied) over a bundle's three plane sets, in storage order:
/// `Σ r_i T°_i` on object pixels, `Σ r_i Tˢ_i` and `Σ r_i D_i` on influence pixels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BlendSums {
    /// `Σ r_i T°_i`, object pixels.
    pub object: Vec<[f32; 3]>,
    /// `Σ r_i Tˢ_i`, influence pixels.
    pub unshadowed: Vec<[f32; 3]>,
    /// `Σ r_i D_i`, influence pixels.
    pub shadow: Vec<[f32; 3]>,
    /// The object's linear radiance per object pixel when something other than its baked
    /// transport gives it (a harmonic-image object, [`crate::harmonics::ObjectHarmonics`]): the
    /// composite then shows these values instead of `albedo ⊙ object`. Empty: the baked object.
    /// The blends leave it alone.
    pub object_radiance: Vec<[f32; 3]>,
}

impl BlendSums {
    /// The object's linear radiance at object pixel `k`: [`Self::object_radiance`] where it is
    /// set, else `albedo ⊙ Σ r_i T°_i`.
    #[inline]
    pub fn object_at(&self, k: usize, albedo: [f32; 3]) -> [f32; 3] {
        match self.object_radiance.get(k) {
            Some(v) => *v,
            None => {
                let s = self.object[k];
                [albedo[0] * s[0], albedo[1] * s[1], albedo[2] * s[2]]
            }
        }
    }

    /// `self += Σ_s L_s · T_s` for sources that are not planes of the bundle (a sun's disk, a
    /// near patch): `scalar` gives each source's transport on the three sets (object,
    /// unshadowed, shadow) and its radiance, `rgb` a per-channel transport (a disk's bounced
    /// light, `L_s ⊙ I_s`). One pass over each set however many sources, in parallel over chunks
    /// of pixels; per pixel the scalar sources are added in order, then the RGB ones. A scalar
    /// plane all zero in a chunk (outside a source's shadow, most of the shadow set) is read, not
    /// added.
    ///
    /// # Panics
    /// If a source's plane is not of its set's length (frames of another bundle).
    pub fn add_sources(
        &mut self,
        scalar: &[([&[f32]; 3], Vec3)],
        rgb: &[([&[[f32; 3]]; 3], Vec3)],
    ) {
        let sets = [&mut self.object, &mut self.unshadowed, &mut self.shadow];
        for (k, set) in sets.into_iter().enumerate() {
            for (t, _) in scalar {
                assert_eq!(t[k].len(), set.len(), "a blend of this bundle");
            }
            for (t, _) in rgb {
                assert_eq!(t[k].len(), set.len(), "a blend of this bundle");
            }
            if scalar.is_empty() && rgb.is_empty() {
                continue;
            }
            // At 640×480 three sets of 0.3 M pixels, a blend's worth of one frame (one thread
            // took 2–5 ms per source).
            const CHUNK: usize = 8192;
            use rayon::prelude::*;
            set.par_chunks_mut(CHUNK).enumerate().for_each(|(c, s)| {
                let (at, len) = (c * CHUNK, s.len());
                for (t, l) in scalar {
                    let t = &t[k][at..at + len];
                    if t.iter().all(|&t| t == 0.0) {
                        continue;
                    }
                    let l = l.to_array();
                    for (s, &t) in s.iter_mut().zip(t) {
                        s[0] += l[0] * t;
                        s[1] += l[1] * t;
                        s[2] += l[2] * t;
                    }
                }
                for (t, l) in rgb {
                    let (l, t) = (l.to_array(), &t[k][at..at + len]);
                    for (s, t) in s.iter_mut().zip(t) {
                        for c in 0..3 {
                            s[c] += l[c] * t[c];
                        }
                    }
                }
            });
        }
    }
}
