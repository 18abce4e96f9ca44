//! Pipeline files (`pipelines/*.toml`): the camera, the dome, the bake settings and the scene.
//!
//! Unknown keys are errors (a typo must not silently fall back to a default). Relative paths inside a
//! pipeline file are relative to the file.

use crate::bake::BakeSpec;
use crate::bounds::{self, OutOfBounds};
use crate::calib::CalibError;
use crate::dome::{Dome, DomeError, DomeSpec};
use crate::scene::{Camera, CameraSpec, Scene, SceneError, SceneSpec};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Typed TOML edits ([`crate::edit`]), here too for the tests' fixtures that make pipeline
/// variants with them.
pub use crate::edit::{self, TomlEdit};

/// A pipeline file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineFile {
    /// The real camera.
    pub camera: CameraSpec,
    /// The light dome.
    #[serde(default)]
    pub dome: DomeSpec,
    /// Bake settings.
    #[serde(default)]
    pub bake: BakeSpec,
    /// The scene model.
    pub scene: SceneSpec,
    /// The live pipeline: sources, sink, policy (`relight run`).
    #[serde(default)]
    pub run: crate::pipeline::RunSpec,
    /// How the virtual object's own pixels are made (default: from the bundle's cell frames).
    #[serde(default)]
    pub object: ObjectSpec,
    /// A room's near sources beside the dome (`[near]`, paper §2.1): its mesh and where the probe
    /// stands in it. None: all light is distant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near: Option<crate::near::NearSpec>,
}

/// The `[object]` section: where the object's appearance comes from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Harmonic images of the object (`relight sample harmonics … -o object.harm.exr`, relative to
    /// the pipeline file): its pixels are relit from them at every lighting update
    /// ([`crate::harmonics::ObjectHarmonics`]) instead of from the bundle's `O_i`, which then only
    /// carries the object's shadows. Needed for glossy parts, which a bundle cannot hold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub harmonics: Option<PathBuf>,
    /// The window on the light's coefficients against ringing (`none`, `hann`, `lanczos`;
    /// [`crate::harmonics::ShWindow`]): a glossy object under the sun shows bands without one,
    /// a blur with one (`relight bench harmonics --windows` measures both).
    #[serde(default)]
    pub window: crate::harmonics::ShWindow,
}

impl Pipeline {
    /// The run's choices ([`crate::pipeline::RunMode`]), with `relight run --backend` when given:
    /// the one place a `[run]` section's combinations are checked.
    ///
    /// # Errors
    /// The combination refused, the file named.
    pub fn mode(
        &self,
        backend: Option<crate::gpu::Backend>,
    ) -> Result<crate::pipeline::RunMode, String> {
        let from = backend.map_or(
            crate::pipeline::BackendFrom::File,
            crate::pipeline::BackendFrom::CommandLine,
        );
        run_mode(&self.file, from).map_err(|why| format!("{}: {why}", self.path.display()))
    }

    /// `[object] harmonics`, resolved against the pipeline file's directory.
    pub fn harmonics_path(&self) -> Option<PathBuf> {
        let base = self.path.parent().unwrap_or(Path::new("."));
        self.file.object.harmonics.as_ref().map(|h| base.join(h))
    }
}

/// Errors loading a pipeline file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read pipeline file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, or a wrong type.
    #[error("pipeline file {path}: {why}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (names the key and the line).
        why: String,
    },
    /// The camera is unusable.
    #[error(transparent)]
    Camera(#[from] CalibError),
    /// The scene is unusable.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A number outside its bounds ([`crate::bounds`]).
    #[error("pipeline file {path}: {source}")]
    Bound {
        /// The file.
        path: PathBuf,
        /// The key, the value and the allowed range.
        source: OutOfBounds,
    },
    /// The `[near]` room's mesh is unusable.
    #[error(transparent)]
    Room(#[from] crate::near::RoomError),
    /// The dome is unusable.
    #[error("pipeline file {path}: {source}")]
    Dome {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: DomeError,
    },
}

/// A loaded pipeline: everything built and checked.
#[derive(Debug)]
pub struct Pipeline {
    /// Where it came from.
    pub path: PathBuf,
    /// The file as parsed.
    pub file: PipelineFile,
    /// The camera.
    pub camera: Camera,
    /// The scene.
    pub scene: Scene,
    /// The dome.
    pub dome: Dome,
    /// The `[near]` room, loaded.
    pub room: Option<crate::near::Room>,
}

impl Pipeline {
    /// Load and check a pipeline file.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file and what is wrong.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            bounds::read_text(path, bounds::MAX_TEXT_FILE).map_err(|source| ConfigError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        Self::from_str(&text, path)
    }

    /// The embedded adaptive demo: the demo scene with 100 coarse cells split 8 × 8 and the cut.
    ///
    /// # Errors
    /// Only if the embedded file were broken (a test guards it).
    pub fn demo_adaptive() -> Result<Self, ConfigError> {
        Self::from_str(
            crate::demo::DEMO_ADAPTIVE_PIPELINE,
            Path::new("pipelines/demo-adaptive.toml"),
        )
    }

    /// The embedded demo pipeline. Its relative paths resolve against `pipelines/`.
    ///
    /// # Errors
    /// Only if the embedded file were broken (a test guards it).
    pub fn demo() -> Result<Self, ConfigError> {
        Self::from_str(crate::demo::DEMO_PIPELINE, Path::new("pipelines/demo.toml"))
    }

    /// Parse `text` as if read from `path`.
    ///
    /// # Errors
    /// [`ConfigError`] naming `path`.
    pub fn from_str(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let table = resolve_extends(text, path, 0)?;
        let file: PipelineFile = PipelineFile::deserialize(table).map_err(|e| {
            // A merged table has no positions; a file without `extends` is parsed again from its text
            // so that the message names the line.
            let why = match toml::from_str::<PipelineFile>(text) {
                Err(spanned) if !text.contains("extends") => spanned.to_string(),
                _ => format!("{e} (in the file merged with what it `extends`)"),
            };
            ConfigError::Parse {
                path: path.to_path_buf(),
                why,
            }
        })?;
        check_bounds(&file).map_err(|source| ConfigError::Bound {
            path: path.to_path_buf(),
            source,
        })?;
        run_mode(&file, crate::pipeline::BackendFrom::File).map_err(|why| ConfigError::Parse {
            path: path.to_path_buf(),
            why,
        })?;
        let camera = file.camera.build(path)?;
        let scene = Scene::build(&file.scene, path)?;
        let dome = Dome::new(file.dome).map_err(|source| ConfigError::Dome {
            path: path.to_path_buf(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let room = file
            .near
            .as_ref()
            .map(|n| crate::near::Room::load(&base.join(&n.room)))
            .transpose()?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            camera,
            scene,
            dome,
            room,
        })
    }

    /// Where `relight demo`, `relight run` and the benches cache this scene's bundle:
    /// `out/bundles/<scene hash>.bundle`.
    pub fn cache_path(&self) -> PathBuf {
        Path::new("out")
            .join("bundles")
            .join(format!("{:016x}.bundle", self.scene_hash()))
    }

    /// A stable 64-bit hash of everything that determines the baked frames: the camera as resolved
    /// (the values of an OpenCV file it points to, not its name), the dome, the bake settings, the
    /// scene description, the scene's meshes as loaded (vertices, normals, triangles: an edited
    /// OBJ changes it), and the version of the bake's sampling code
    /// ([`crate::transport::SAMPLING_VERSION`]).
    pub fn scene_hash(&self) -> u64 {
        // FNV-1a, 64-bit (the `fnv` crate): stable across Rust releases, unlike std's hashers.
        use std::hash::Hasher;
        let mut h = fnv::FnvHasher::default();
        h.write(&crate::transport::SAMPLING_VERSION.to_le_bytes());
        // `Debug` prints every f64 in its shortest round-trip form: the resolved lens and pose, bit
        // for bit.
        h.write(format!("{:?}", self.camera).as_bytes());
        // The [run] section changes nothing that is baked.
        let described = serde_json::to_vec(&(
            &self.file.camera,
            &self.file.dome,
            &self.file.bake,
            &self.file.scene,
        ))
        .unwrap_or_default();
        h.write(&described);
        for set in [self.scene.object(), self.scene.proxies()] {
            let mesh = set.mesh();
            for p in mesh.positions.iter().chain(&mesh.normals) {
                for v in p.to_array() {
                    h.write(&v.to_le_bytes());
                }
            }
            for t in &mesh.triangles {
                for i in t {
                    h.write(&i.to_le_bytes());
                }
            }
        }
        h.finish()
    }
}

/// The run's choices of `f` ([`crate::pipeline::RunMode`]), the backend from `backend`.
fn run_mode(
    f: &PipelineFile,
    backend: crate::pipeline::BackendFrom,
) -> Result<crate::pipeline::RunMode, String> {
    use crate::pipeline::ObjectChoice;
    let object = match f.object.harmonics {
        Some(_) => ObjectChoice::Harmonics,
        None => ObjectChoice::Bundle,
    };
    let mode = crate::pipeline::RunMode::new(&f.run, object, f.bake.fine_split.is_some(), backend)?;
    if let Some(near) = &f.near {
        near.check()?;
        check_near(&mode)?;
    }
    Ok(mode)
}

/// What `[near]` does not combine with (yet): the room's lamps are patches (measured through the
/// map, or solved from the shadows), so not also the sun stage's disks; a harmonic-image object
/// is relit from the dome's cells alone.
pub fn check_near(mode: &crate::pipeline::RunMode) -> Result<(), String> {
    use crate::pipeline::{LightChoice, ObjectChoice};
    let why = match mode.light {
        LightChoice::Probe => None,
        LightChoice::ProbeWithSun(_) => Some(
            "[run] sun: the room's lamps are patches of the map, measured where they are;              remove [run] sun (a sun through a window stays on the dome's cells)",
        ),
        LightChoice::Shadows(_) => None,
        LightChoice::ShadowsWithSun(..) => Some(
            "[run] light = { kind = \"shadows\" } and [run] sun: the room's lamps are patches \
             solved from the shadows; remove [run] sun",
        ),
    };
    if let Some(why) = why {
        return Err(format!("[near] with {why}"));
    }
    if mode.object == ObjectChoice::Harmonics {
        return Err(
            "[near] with [object] harmonics: the harmonic images are relit from the \
                    dome's cells alone; remove one"
                .into(),
        );
    }
    Ok(())
}

/// Every number of a pipeline file that sizes an allocation or a wait, against [`crate::bounds`],
/// before anything is built.
fn check_bounds(f: &PipelineFile) -> Result<(), OutOfBounds> {
    use crate::pipeline::{CameraSpec, ProbeSpec};
    let run = &f.run;
    bounds::whole("[run] ring", run.ring as u64, 1, bounds::MAX_RING)?;
    bounds::seconds("[run] day_period_s", run.day_period_s)?;
    bounds::whole(
        "[run] day_keyframes",
        run.day_keyframes as u64,
        2,
        bounds::MAX_DAY_KEYFRAMES,
    )?;
    match &run.camera {
        CameraSpec::Synthetic { fps, noise } => {
            bounds::fps("[run.camera] fps", *fps)?;
            bounds::real(
                "[run.camera] noise",
                f64::from(*noise),
                0.0,
                bounds::MAX_NOISE,
            )?;
        }
        CameraSpec::V4l2 {
            width, height, fps, ..
        } => {
            bounds::fps("[run.camera] fps", *fps)?;
            bounds::image(
                "[run.camera] width x height",
                (*width).into(),
                (*height).into(),
            )?;
        }
        CameraSpec::Images { fps, .. } => {
            bounds::fps("[run.camera] fps", *fps)?;
        }
        CameraSpec::Replay { .. } | CameraSpec::Video { .. } => {}
    }
    match &run.probe {
        ProbeSpec::Synthetic { fps, noise } => {
            bounds::fps("[run.probe] fps", *fps)?;
            bounds::real(
                "[run.probe] noise",
                f64::from(*noise),
                0.0,
                bounds::MAX_NOISE,
            )?;
        }
        ProbeSpec::V4l2 {
            width, height, fps, ..
        } => {
            bounds::fps("[run.probe] fps", *fps)?;
            bounds::image(
                "[run.probe] width x height",
                (*width).into(),
                (*height).into(),
            )?;
        }
        ProbeSpec::Images { fps, .. } => {
            bounds::fps("[run.probe] fps", *fps)?;
        }
        ProbeSpec::Replay { .. } | ProbeSpec::Video { .. } => {}
    }
    bounds::whole("[dome] cells", f.dome.cells.into(), 1, bounds::MAX_CELLS)?;
    bounds::whole("[bake] strata", f.bake.strata.into(), 1, bounds::MAX_STRATA)?;
    for (side, v) in ["[bake] tile width", "[bake] tile height"]
        .iter()
        .zip(f.bake.tile)
    {
        bounds::whole(side, v.into(), 1, bounds::MAX_SIDE)?;
    }
    for (what, parts) in [
        ("[[scene.object]]", &f.scene.object),
        ("[[scene.proxy]]", &f.scene.proxy),
    ] {
        for part in parts.iter() {
            use crate::scene::ShapeSpec;
            let segments = match &part.shape {
                ShapeSpec::Sphere { segments, .. }
                | ShapeSpec::Cylinder { segments, .. }
                | ShapeSpec::Torus { segments, .. } => *segments,
                _ => None,
            };
            if let Some(n) = segments {
                bounds::whole(
                    &format!("{what} segments"),
                    n.into(),
                    1,
                    bounds::MAX_SEGMENTS,
                )?;
            }
        }
    }
    if let Some(k) = f.bake.fine_split {
        bounds::whole("[bake] fine_split", k.into(), 1, 64)?;
        let fine = u64::from(f.dome.cells) * u64::from(k) * u64::from(k);
        bounds::whole(
            "[dome] cells × [bake] fine_split²",
            fine,
            1,
            bounds::MAX_CELLS,
        )?;
    }
    Ok(())
}

/// How deep `extends` chains may go (a guard against cycles).
const MAX_EXTENDS: usize = 8;

/// Parse `text` and, if it says `extends = "base.toml"`, lay it over that file (relative to `path`;
/// `demo.toml` falls back to the embedded demo), tables merged key by key, the extending file winning.
fn resolve_extends(text: &str, path: &Path, depth: usize) -> Result<toml::Table, ConfigError> {
    let parse_err = |why: String| ConfigError::Parse {
        path: path.to_path_buf(),
        why,
    };
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| parse_err(e.to_string()))?;
    let Some(base) = table.remove("extends") else {
        return Ok(table);
    };
    let base = base
        .as_str()
        .ok_or_else(|| parse_err("`extends` must be a file name".into()))?;
    if depth >= MAX_EXTENDS {
        return Err(parse_err(format!(
            "`extends` chain deeper than {MAX_EXTENDS} (a cycle?)"
        )));
    }
    let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
    let base_text = if base_path.ends_with("demo.toml") && !base_path.exists() {
        crate::demo::DEMO_PIPELINE.to_string()
    } else {
        bounds::read_text(&base_path, bounds::MAX_TEXT_FILE).map_err(|source| ConfigError::Io {
            path: base_path.clone(),
            source,
        })?
    };
    let mut merged = resolve_extends(&base_text, &base_path, depth + 1)?;
    merge(&mut merged, table);
    Ok(merged)
}

/// Merge `from` over `into`. A table with a `kind` key is one choice of a tagged enum (a source,
/// a sink, a domain): it replaces the base's choice whole instead of mixing fields of both; so
/// does a `pose` (its two forms, look-at and `R`/`t`, do not mix).
fn merge(into: &mut toml::Table, from: toml::Table) {
    for (k, v) in from {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b))
                if !b.contains_key("kind") && k != "pose" =>
            {
                merge(a, b)
            }
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}
