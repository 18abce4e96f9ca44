//! The evaluation harness: what measures relight rather than runs it. The truth renderer
//! ([`truth`]), the synthetic world and its sensors ([`synth`], [`world`]), the synthetic day's
//! camera and probe sources ([`synthetic`]), accuracy metrics ([`accuracy`]), the speed/accuracy
//! bench ([`trade`]) and the light-from-shadows bench ([`shadows`]). The runtime (`stream`, `io`, `pipeline`, `light`, `blend`, `composite`) never
//! imports this module (`tests/architecture.rs` checks it); it builds on the runtime.

pub mod accuracy;
pub mod bounces;
pub mod demo;
pub mod flicker;
pub mod harmonics;
pub mod near;
pub mod pose;
pub mod rig;
pub mod shadows;
pub mod synth;
pub mod synthetic;
pub mod trade;
pub mod truth;
pub mod world;
