//! `pipeline::RunMode`, the one place a `[run]` section's combinations are checked: every
//! combination of the options it reads, against the rules as the pipeline file's reader and
//! `relight run` applied them before they were gathered there (written out again here, plainly,
//! as the oracle), so that a combination is refused exactly when one rule refuses it, and an
//! accepted one is one value of each choice.

use relight::blend::temporal::TemporalSettings;
use relight::gpu::Backend;
use relight::pipeline::{
    BackendFrom, BlendChoice, CameraGainMode, LightChoice, LightSpec, ObjectChoice, RunMode,
    RunSpec,
};

/// One combination of the options.
#[derive(Debug, Clone, Copy)]
struct Options {
    shadows: bool,
    sun: bool,
    fill: bool,
    temporal: bool,
    backend: Backend,
    harmonics: bool,
    nested: bool,
    track: bool,
}

impl Options {
    fn spec(&self) -> RunSpec {
        RunSpec {
            light: if self.shadows {
                LightSpec::Shadows {
                    max_pixels: 3000,
                    lambda: None,
                    albedo: None,
                }
            } else {
                LightSpec::Probe
            },
            sun: self.sun.then(Default::default),
            ambient_fill: self.fill,
            temporal: self.temporal.then(TemporalSettings::default),
            backend: self.backend,
            camera_gain: if self.track {
                CameraGainMode::Track
            } else {
                CameraGainMode::Fixed
            },
            ..RunSpec::default()
        }
    }

    /// The rules, one by one: which refuses this combination (the first, in the order they were
    /// checked), if any.
    fn refused_by(&self) -> Option<&'static str> {
        let gpu = self.backend != Backend::Cpu;
        [
            (
                self.harmonics && (gpu || self.nested),
                "does not combine with",
            ),
            (gpu && (self.temporal || self.fill), "cpu-only"),
            (
                self.sun && (self.temporal || self.fill),
                "[run] sun runs with the plain blend",
            ),
            (self.temporal && self.fill, "do not combine"),
            (self.fill && self.nested, "applies to flat bundles"),
            (self.track && self.backend == Backend::Gpu, "camera_gain"),
        ]
        .into_iter()
        .find(|(on, _)| *on)
        .map(|(_, why)| why)
    }
}

fn every_combination() -> Vec<Options> {
    let mut all = Vec::new();
    for bits in 0u32..(1 << 7) {
        for backend in [Backend::Cpu, Backend::Gpu, Backend::Auto] {
            let b = |k: u32| bits & (1 << k) != 0;
            all.push(Options {
                shadows: b(0),
                sun: b(1),
                fill: b(2),
                temporal: b(3),
                backend,
                harmonics: b(4),
                nested: b(5),
                track: b(6),
            });
        }
    }
    all
}

#[test]
fn every_combination_is_refused_exactly_when_a_rule_refuses_it() {
    let (mut accepted, mut refused) = (0, 0);
    for o in every_combination() {
        let object = if o.harmonics {
            ObjectChoice::Harmonics
        } else {
            ObjectChoice::Bundle
        };
        let got = RunMode::new(&o.spec(), object, o.nested, BackendFrom::File);
        match (o.refused_by(), got) {
            (Some(why), Err(e)) => {
                assert!(
                    e.contains(why),
                    "{o:?}: refused with {e:?}, expected {why:?}"
                );
                refused += 1;
            }
            (None, Ok(mode)) => {
                // One value of each choice, as the options say.
                let light = match (o.shadows, o.sun) {
                    (true, true) => matches!(mode.light, LightChoice::ShadowsWithSun(..)),
                    (true, false) => matches!(mode.light, LightChoice::Shadows(_)),
                    (false, true) => matches!(mode.light, LightChoice::ProbeWithSun(_)),
                    (false, false) => mode.light == LightChoice::Probe,
                };
                let blend = match (o.temporal, o.fill, o.backend) {
                    (true, _, _) => matches!(mode.blend, BlendChoice::Temporal(_)),
                    (false, true, _) => mode.blend == BlendChoice::AmbientFill,
                    (false, false, Backend::Cpu) => mode.blend == BlendChoice::Plain,
                    (false, false, b) => mode.blend == BlendChoice::Device(b),
                };
                assert!(light && blend, "{o:?} gave {mode:?}");
                assert_eq!(mode.object == ObjectChoice::Harmonics, o.harmonics, "{o:?}");
                assert_eq!(mode.track_exposure, o.track, "{o:?}");
                accepted += 1;
            }
            (want, got) => panic!("{o:?}: expected refusal {want:?}, got {got:?}"),
        }
    }
    // Both kinds of answer occur, many times each (the oracle is not one-sided): of the 384
    // combinations the rules accept 68 (56 before the light from shadows took `[run] sun`: the
    // 12 more are shadows + sun without temporal reuse or ambient fill, where the other rules
    // allow them).
    assert_eq!((accepted, refused), (68, 316));
}

/// `relight run --backend` over a file that says `cpu`: refused with the flag's own words (the
/// harmonic-image object only for `gpu`; with `auto` it is refused when a GPU is found).
#[test]
fn the_command_lines_backend_is_checked_with_its_own_words() {
    let temporal = RunSpec {
        temporal: Some(TemporalSettings::default()),
        ..RunSpec::default()
    };
    let e = RunMode::new(
        &temporal,
        ObjectChoice::Bundle,
        false,
        BackendFrom::CommandLine(Backend::Gpu),
    )
    .unwrap_err();
    assert!(
        e.contains("--backend Gpu") && e.contains("--backend cpu"),
        "{e}"
    );
    let plain = RunSpec::default();
    let e = RunMode::new(
        &plain,
        ObjectChoice::Harmonics,
        false,
        BackendFrom::CommandLine(Backend::Gpu),
    )
    .unwrap_err();
    assert!(e.contains("not with --backend gpu"), "{e}");
    let mode = RunMode::new(
        &plain,
        ObjectChoice::Harmonics,
        false,
        BackendFrom::CommandLine(Backend::Auto),
    )
    .unwrap();
    assert_eq!(mode.blend, BlendChoice::Device(Backend::Auto));
    // The file's own `gpu` with the object is refused when the file is read.
    let gpu_file = RunSpec {
        backend: Backend::Gpu,
        ..RunSpec::default()
    };
    assert!(RunMode::new(&gpu_file, ObjectChoice::Harmonics, false, BackendFrom::File).is_err());
}
