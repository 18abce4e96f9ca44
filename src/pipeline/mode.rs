//! What a run does at each update, read off a pipeline file's `[run]` (and `relight run
//! --backend`) and checked once, before anything is baked or built: one value of each choice.
//!
//! A `[run]` section names its options one by one (`light`, `sun`, `ambient_fill`, `temporal`,
//! `backend`, `camera_gain`); [`RunMode::new`] turns them into a [`LightChoice`], a
//! [`BlendChoice`] and an [`ObjectChoice`], refusing the combinations that have no meaning —
//! with the messages the pipeline file's user sees. [`super::Method`] is the same choices with
//! what they need built ([`LightInput`](super::LightInput), [`Blend`](super::Blend),
//! [`Object`](super::Object)).

use super::{CameraGainMode, RunSpec};
use crate::blend::temporal::TemporalSettings;
use crate::gpu::Backend;
use crate::inverse::ShadowSettings;
use crate::sun::SunSettings;

/// Where the light comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum LightChoice {
    /// The probe, sampled on the dome.
    Probe,
    /// The probe, its sun and lamps as sources of their own (`[run] sun`).
    ProbeWithSun(SunSettings),
    /// The camera frames' shadows (`[run] light = { kind = "shadows" }`).
    Shadows(ShadowSettings),
    /// The camera frames' shadows, the suns and lamps found in them as sources of their own
    /// (`[run] light = { kind = "shadows" }` with `[run] sun`).
    ShadowsWithSun(ShadowSettings, SunSettings),
}

impl LightChoice {
    /// The light from shadows' settings, when the light is solved from the camera's shadows.
    pub fn shadow_settings(&self) -> Option<ShadowSettings> {
        match self {
            LightChoice::Shadows(s) | LightChoice::ShadowsWithSun(s, _) => Some(*s),
            _ => None,
        }
    }

    /// `[run] sun`'s settings, when the sun and lamps are sources of their own.
    pub fn sun_settings(&self) -> Option<SunSettings> {
        match self {
            LightChoice::ProbeWithSun(s) | LightChoice::ShadowsWithSun(_, s) => Some(*s),
            _ => None,
        }
    }
}

/// How the chosen sources are blended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BlendChoice {
    /// The plain blend on the CPU.
    Plain,
    /// `[run] ambient_fill = true` (flat bundles).
    AmbientFill,
    /// `[run] temporal`.
    Temporal(TemporalSettings),
    /// The plain blend on a GPU: `Backend::Gpu`, or `Backend::Auto` (the CPU's plain blend when
    /// there is no hardware adapter).
    Device(Backend),
}

/// What makes the object's pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectChoice {
    /// The bundle's `O_i`.
    Bundle,
    /// `[object] harmonics`.
    Harmonics,
}

/// Where the backend was set: the pipeline file, or `relight run --backend` over it (the
/// messages name the one the user wrote).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendFrom {
    /// `[run] backend`.
    File,
    /// `--backend`.
    CommandLine(Backend),
}

/// A run's choices, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMode {
    /// Where the light comes from.
    pub light: LightChoice,
    /// How it is blended, and where.
    pub blend: BlendChoice,
    /// What makes the object's pixels.
    pub object: ObjectChoice,
    /// `[run] camera_gain = "track"`.
    pub track_exposure: bool,
}

impl RunMode {
    /// The choices of `run`, for an object of `object` kind and a bake that is `nested`
    /// (`[bake] fine_split`).
    ///
    /// # Errors
    /// A message naming the options that do not combine and what to change, as the pipeline
    /// file's reader shows it (prefixed with the file's path by the caller).
    pub fn new(
        run: &RunSpec,
        object: ObjectChoice,
        nested: bool,
        backend: BackendFrom,
    ) -> Result<Self, String> {
        let device = match backend {
            BackendFrom::File => run.backend,
            BackendFrom::CommandLine(b) => b,
        };
        check_object(object, device, nested, backend)?;
        let blend = blend_choice(run, device, nested, backend)?;
        let light = light_choice(run);
        let track_exposure = run.camera_gain == CameraGainMode::Track;
        if track_exposure && device == Backend::Gpu {
            return Err(TRACK_ON_GPU.into());
        }
        Ok(Self {
            light,
            blend,
            object,
            track_exposure,
        })
    }
}

/// A harmonic-image object on the GPU, refused.
pub const HARMONICS_ON_GPU: &str =
    "[object] harmonics relights the object on the CPU: not with --backend gpu";

/// Exposure tracking on the GPU compositor, refused.
pub const TRACK_ON_GPU: &str = "[run] camera_gain = \"track\" scales the object's pixels on the \
                                CPU compositor: not with --backend gpu";

/// `[object] harmonics` relights the object on the CPU from all cells of a flat dome (and the
/// sources of `[run] sun`): not with the GPU path (which makes the object's bytes itself) or a
/// nested dome.
fn check_object(
    object: ObjectChoice,
    device: Backend,
    nested: bool,
    backend: BackendFrom,
) -> Result<(), String> {
    if object == ObjectChoice::Bundle {
        return Ok(());
    }
    // Over the file's backend (checked with it when the file was read), `--backend auto` is
    // refused only if it finds a GPU ([`HARMONICS_ON_GPU`], when the run is built).
    match backend {
        BackendFrom::CommandLine(Backend::Gpu) => return Err(HARMONICS_ON_GPU.into()),
        BackendFrom::CommandLine(_) => return Ok(()),
        BackendFrom::File => {}
    }
    let other = [
        (
            device != Backend::Cpu,
            "[run] backend = \"gpu\" or \"auto\" (the GPU makes the object's bytes itself)",
        ),
        (
            nested,
            "[bake] fine_split (harmonics are projected from a flat dome's cells)",
        ),
    ];
    match other.iter().find(|(on, _)| *on) {
        Some((_, what)) => Err(format!(
            "[object] harmonics relights the object on the CPU from a flat dome's cells: it does \
             not combine with {what}"
        )),
        None => Ok(()),
    }
}

/// The blend `run` asks for, on `device`.
fn blend_choice(
    run: &RunSpec,
    device: Backend,
    nested: bool,
    backend: BackendFrom,
) -> Result<BlendChoice, String> {
    if device != Backend::Cpu && (run.temporal.is_some() || run.ambient_fill) {
        return Err(match backend {
            BackendFrom::File => format!(
                "[run] backend = {device:?} runs the plain blend of the kept cells; temporal \
                 reuse and ambient_fill are CPU-only: remove them or use backend = \"cpu\""
            )
            .to_lowercase(),
            BackendFrom::CommandLine(_) => format!(
                "--backend {device:?} runs the plain blend; temporal reuse and ambient_fill are \
                 CPU-only (remove them or use --backend cpu)"
            ),
        });
    }
    if let Some(sun) = &run.sun {
        sun.check()?;
        let other = [
            (run.temporal.is_some(), "temporal"),
            (run.ambient_fill, "ambient_fill"),
        ];
        if let Some((_, what)) = other.iter().find(|(on, _)| *on) {
            return Err(format!(
                "[run] sun runs with the plain blend (CPU or GPU), its disks added to the kept \
                 cells' blend: it does not combine with {what}"
            ));
        }
    }
    run.light_filter.check()?;
    if let Some(t) = &run.temporal {
        t.check()?;
        if run.ambient_fill {
            return Err(
                "[run] temporal and ambient_fill = true do not combine: choose one (temporal \
                 reuse makes updates cheaper, ambient fill more accurate at the same pruning)"
                    .into(),
            );
        }
        return Ok(BlendChoice::Temporal(*t));
    }
    if run.ambient_fill {
        if nested {
            return Err(
                "[run] ambient_fill = true applies to flat bundles, but this one is nested (its \
                 cut already carries the cells it does not blend in their parents); remove \
                 ambient_fill"
                    .into(),
            );
        }
        return Ok(BlendChoice::AmbientFill);
    }
    Ok(match device {
        Backend::Cpu => BlendChoice::Plain,
        d => BlendChoice::Device(d),
    })
}

/// The light input `run` asks for (its combinations with the blend checked by [`blend_choice`]).
fn light_choice(run: &RunSpec) -> LightChoice {
    match (run.light.shadow_settings(), run.sun) {
        (Some(s), Some(sun)) => LightChoice::ShadowsWithSun(s, sun),
        (Some(s), None) => LightChoice::Shadows(s),
        (None, Some(s)) => LightChoice::ProbeWithSun(s),
        (None, None) => LightChoice::Probe,
    }
}
