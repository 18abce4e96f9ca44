//! Blending reference frames with light weights: `I_o = Σ r_i O_i`, `I_s = Σ r_i S_i`.
//!
//! [`reference`](mod@reference) is the plain loop, the oracle every fast path is tested against; [`tiled`] is the
//! CPU fast path.

pub mod ambient;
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
}
