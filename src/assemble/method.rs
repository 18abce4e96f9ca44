//! What a run's [`Method`] borrows, built from its pipeline file and its checked [`RunMode`]: the
//! probe's sampler, the light model's energies, the composite plan, and each choice's own part —
//! the ambient fill's frame, the shadow solver, the bundle on the GPU, the sun's detector and
//! tracer, the harmonic-image object. `relight run`, the tests and the benches build a run the
//! same way: [`RunParts::new`], then [`RunParts::method`].

use super::AssembleError;
use crate::blend::ambient::AmbientFill;
use crate::bundle::Bundle;
use crate::calib::ProbeCalib;
use crate::composite::CompositePlan;
use crate::config::Pipeline;
use crate::gpu::{Backend, GpuContext, GpuLighting};
use crate::harmonics::ObjectHarmonics;
use crate::inverse::ShadowLight;
use crate::light::{CutBudget, LightModel};
use crate::near::{FramesFrom, NearLight, NearTrace};
use crate::pipeline::{
    Blend, BlendChoice, HARMONICS_ON_GPU, LightInput, Method, Object, RunMode, TRACK_ON_GPU,
};
use crate::probe::ProbeSampler;
use crate::sun::{SunDetector, SunLight, SunRule, SunTracer};
use std::time::Instant;

/// A run's parts: everything its [`Method`] borrows.
pub struct RunParts<'a> {
    /// The pipeline.
    pub pipeline: &'a Pipeline,
    /// The bundle.
    pub bundle: &'a Bundle,
    /// The checked choices.
    pub mode: RunMode,
    /// The probe's pixel → cell table.
    pub sampler: ProbeSampler,
    /// Per-source energy.
    pub energy: Vec<f64>,
    /// Per fine cell of a nested bundle (empty for a flat one).
    pub variation: Vec<f64>,
    /// The cut's budget (the default for a flat bundle, which is pruned instead).
    pub cut: CutBudget,
    /// The bundle's raster plan.
    pub plan: CompositePlan,
    fill: Option<AmbientFill>,
    shadows: Option<ShadowLight>,
    gpu: Option<GpuLighting>,
    sun: Option<SunLight<'a>>,
    harmonics: Option<ObjectHarmonics>,
    near: Option<NearLight>,
}

impl<'a> RunParts<'a> {
    /// Build the parts of `mode` for `bundle` (`p`'s, cached or baked) with the probe `calib`;
    /// `say` is told what each part is, one line each, as `relight run` prints them.
    ///
    /// # Errors
    /// [`AssembleError`] naming the pipeline file, the GPU or the file at fault.
    pub fn new(
        p: &'a Pipeline,
        bundle: &'a Bundle,
        calib: &ProbeCalib,
        mode: RunMode,
        say: &dyn Fn(&str),
    ) -> Result<Self, AssembleError> {
        let cut = crate::light::check_cut(bundle, p.file.run.cut)
            .map_err(|e| AssembleError::Mismatch(format!("{}: {e}", p.path.display())))?;
        say(&crate::light::describe(bundle, p.file.run.pruning, cut));
        let fill = (mode.blend == BlendChoice::AmbientFill).then(|| {
            say("light: ambient fill of the cells pruning drops (one unit frame, blended once)");
            AmbientFill::new(bundle)
        });
        if let BlendChoice::Temporal(t) = mode.blend {
            say(&format!(
                "light: temporal reuse, the changed cells blended onto the last blend, changes \
                 worth {:.2} % of the light left stale, a full blend every {} updates",
                100.0 * t.max_error,
                t.refresh_every
            ));
        }
        let shadows = match mode.light.shadow_settings() {
            Some(settings) => {
                let t0 = Instant::now();
                let light = super::shadow_light(p, bundle, settings)?;
                say(&format!(
                    "{}; observed in {:.1} s; the probe is not used",
                    super::describe_shadow_light(&light),
                    t0.elapsed().as_secs_f64()
                ));
                Some(light)
            }
            _ => None,
        };
        let plan = CompositePlan::new(bundle);
        let gpu = match mode.blend {
            BlendChoice::Device(backend) => gpu_lighting(backend, bundle, &plan, say)?,
            _ => None,
        };
        if gpu.is_some() && mode.track_exposure {
            return Err(AssembleError::Mismatch(format!(
                "{}: {TRACK_ON_GPU}",
                p.path.display()
            )));
        }
        let sun = match mode.light.sun_settings() {
            Some(settings) => {
                say(&format!(
                    "sun: the {} dominant small sources (up to {}) as disks of their own, \
                     traced again when one moves {}°",
                    if mode.light.shadow_settings().is_some() {
                        "real shadows'"
                    } else {
                        "probe's"
                    },
                    settings.max_sources,
                    settings.retrace_deg
                ));
                Some(SunLight {
                    detector: SunDetector::new(calib, SunRule::default()),
                    tracer: SunTracer {
                        camera: &p.camera,
                        scene: &p.scene,
                        bundle,
                        side: settings.side,
                    },
                    settings,
                })
            }
            _ => None,
        };
        let harmonics = super::object_harmonics(p, bundle)?;
        if harmonics.is_some() && gpu.is_some() {
            return Err(AssembleError::Mismatch(format!(
                "{}: {HARMONICS_ON_GPU}",
                p.path.display()
            )));
        }
        if let Some(h) = &harmonics {
            say(&format!(
                "object: relit from {} harmonic images (band {}, window {}) of {}; the bundle \
                 gives its shadows",
                crate::harmonics::harmonic_count(h.band()),
                h.band(),
                p.file.object.window.name(),
                p.harmonics_path().unwrap_or_default().display()
            ));
        }
        let near = near_light(p, bundle, calib, &mode, say)?;
        if mode.track_exposure {
            say("camera gain: tracked from the unshadowed scene, the object's pixels following it");
        }
        Ok(Self {
            pipeline: p,
            bundle,
            mode,
            sampler: ProbeSampler::new(calib, crate::light::sampling_dome(bundle)),
            energy: crate::prune::cell_energy(bundle),
            variation: crate::cut::fine_variation(bundle),
            cut,
            plan,
            fill,
            shadows,
            gpu,
            sun,
            harmonics,
            near,
        })
    }

    /// The run's method; `overlay` draws the object's silhouette and its shadow's outline on
    /// every output frame (`relight run --overlay`).
    pub fn method(&self, overlay: bool) -> Method<'_> {
        let light = match (&self.shadows, &self.sun) {
            (Some(s), _) if self.near.is_some() => {
                LightInput::ShadowsWithNear(s, self.near.as_ref().expect("checked"))
            }
            _ if self.near.is_some() => {
                LightInput::ProbeWithNear(self.near.as_ref().expect("checked"))
            }
            (Some(s), Some(sun)) => LightInput::ShadowsWithSun(s, sun),
            (Some(s), None) => LightInput::Shadows(s),
            (None, Some(s)) => LightInput::ProbeWithSun(s),
            (None, None) => LightInput::Probe,
        };
        let blend = match (&self.gpu, &self.fill, self.mode.blend) {
            (Some(g), _, _) => Blend::Gpu(g),
            (None, Some(f), _) => Blend::AmbientFill(f),
            (None, None, BlendChoice::Temporal(t)) => Blend::Temporal(t),
            _ => Blend::Plain,
        };
        Method {
            bundle: self.bundle,
            sampler: &self.sampler,
            energy: &self.energy,
            plan: &self.plan,
            model: LightModel::for_bundle(
                self.bundle,
                self.pipeline.file.run.pruning,
                self.cut,
                &self.variation,
            ),
            light,
            blend,
            object: self
                .harmonics
                .as_ref()
                .map_or(Object::Bundle, Object::Harmonics),
            light_filter: self.pipeline.file.run.light_filter,
            overlay,
            track_exposure: self.mode.track_exposure,
        }
    }

    /// The light-from-shadows solver, when the light comes from the camera's shadows.
    pub fn shadow_light(&self) -> Option<&ShadowLight> {
        self.shadows.as_ref()
    }

    /// [`RunParts::shadow_light`], to change (another albedo map: `relight still --albedo`).
    pub fn shadow_light_mut(&mut self) -> Option<&mut ShadowLight> {
        self.shadows.as_mut()
    }

    /// Whether the sun and lamps are sources of their own.
    pub fn has_sun(&self) -> bool {
        self.sun.is_some()
    }
}

/// The `[near]` room's light for `bundle`: the map from the probe `calib` and every patch's
/// frames, from the cache beside the pipeline's bundle or traced (a bar over the patches).
fn near_light(
    p: &Pipeline,
    bundle: &Bundle,
    calib: &ProbeCalib,
    mode: &RunMode,
    say: &dyn Fn(&str),
) -> Result<Option<NearLight>, AssembleError> {
    let (Some(room), Some(spec)) = (&p.room, &p.file.near) else {
        return Ok(None);
    };
    crate::config::check_near(mode)
        .map_err(|why| AssembleError::Mismatch(format!("{}: {why}", p.path.display())))?;
    if spec.model == crate::near::NearModel::Distant {
        say(&format!(
            "near: the room of {} taken as distant ([near] model = \"distant\"): the whole probe \
             frame on the dome's cells",
            spec.room.display()
        ));
        return Ok(None);
    }
    let cache = p.cache_path();
    let bar = indicatif::ProgressBar::new(room.patches.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "    near [{bar:40}] {pos}/{len} patches traced, {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let trace = NearTrace {
        camera: &p.camera,
        scene: &p.scene,
        bundle,
        scene_hash: bundle.header().scene_hash,
        samples: spec.samples,
    };
    let shadows = mode.light.shadow_settings().is_some();
    let probe = (!shadows).then(|| (calib, spec.probe_at()));
    let (light, from) =
        crate::near::near_light(room, probe, &trace, &cache, &|k| bar.set_position(k));
    bar.finish_and_clear();
    let lamps = room.lamps(crate::near::LAMP_FACTOR).len();
    let how = match &light.map {
        None => format!(
            "their {} objects' radiances solved from the shadows beside the cells the room does \
             not hide",
            light.groups.len()
        ),
        Some(map) => format!(
            "{} seen by the probe at {:?} m, {} filled from their neighbours; the dome's cells \
             take the probe's pixels beyond the room",
            room.patches.len() - map.unseen(),
            spec.probe_position,
            map.unseen()
        ),
    };
    say(&format!(
        "near: {} patches of {} ({how}), their frames {} ({:.1} MB){}",
        room.patches.len(),
        p.file
            .near
            .as_ref()
            .map_or_else(String::new, |n| n.room.display().to_string()),
        match from {
            FramesFrom::Cache(file) => format!("read from {}", file.display()),
            FramesFrom::Traced(s) => format!("traced in {s:.1} s"),
        },
        light.bytes() as f64 / 1e6,
        if lamps > 0 {
            format!("; {lamps} lamps glow in the mesh's materials (the synthetic sources' only)")
        } else {
            String::new()
        }
    ));
    Ok(Some(light))
}

/// The bundle on a GPU of `backend` (`gpu`, or `auto`: none without a hardware adapter).
fn gpu_lighting(
    backend: Backend,
    bundle: &Bundle,
    plan: &CompositePlan,
    say: &dyn Fn(&str),
) -> Result<Option<GpuLighting>, AssembleError> {
    match GpuContext::new(backend)? {
        Some(ctx) => {
            let t0 = Instant::now();
            let g = GpuLighting::new(&ctx, bundle, plan)?;
            say(&format!(
                "backend: GPU {}; bundle uploaded ({:.0} MB in {} bindings, {:.1} s)",
                ctx.describe(),
                g.uploaded_bytes as f64 / 1e6,
                g.chunks,
                t0.elapsed().as_secs_f64()
            ));
            Ok(Some(g))
        }
        None => {
            if backend == Backend::Auto {
                say("backend: auto found no hardware GPU adapter; running on the CPU cores");
            }
            Ok(None)
        }
    }
}
