//! Blending reference frames with light weights: `I_o = Σ r_i O_i`, `I_s = Σ r_i S_i`.
//!
//! [`reference`] is the plain loop, the oracle every fast path is tested against.

pub mod reference;
