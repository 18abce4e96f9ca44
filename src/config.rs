//! Pipeline files (`pipelines/*.toml`): the camera, the dome, the bake settings and the scene.
//!
//! Unknown keys are errors (a typo must not silently fall back to a default). Relative paths inside a
//! pipeline file are relative to the file.

use crate::bake::BakeSpec;
use crate::calib::CalibError;
use crate::dome::{Dome, DomeError, DomeSpec};
use crate::scene::{Camera, CameraSpec, Scene, SceneError, SceneSpec};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The embedded demo pipeline (`pipelines/demo.toml`), so `relight demo` needs no files.
pub const DEMO_PIPELINE: &str = include_str!("../pipelines/demo.toml");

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
}

impl Pipeline {
    /// Load and check a pipeline file.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file and what is wrong.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_str(&text, path)
    }

    /// The embedded demo pipeline. Its relative paths resolve against `pipelines/`.
    ///
    /// # Errors
    /// Only if the embedded file were broken (a test guards it).
    pub fn demo() -> Result<Self, ConfigError> {
        Self::from_str(DEMO_PIPELINE, Path::new("pipelines/demo.toml"))
    }

    /// Parse `text` as if read from `path`.
    ///
    /// # Errors
    /// [`ConfigError`] naming `path`.
    pub fn from_str(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let file: PipelineFile = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
        let camera = file.camera.build(path)?;
        let scene = Scene::build(&file.scene, path)?;
        let dome = Dome::new(file.dome).map_err(|source| ConfigError::Dome {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            camera,
            scene,
            dome,
        })
    }

    /// A stable 64-bit hash of everything that determines the baked frames: the parsed camera, dome,
    /// bake settings, scene description, and the scene's triangles (so an edited OBJ changes it).
    pub fn scene_hash(&self) -> u64 {
        let mut h = Fnv1a::default();
        let described = serde_json::to_vec(&(
            &self.file.camera,
            &self.file.dome,
            &self.file.bake,
            &self.file.scene,
        ))
        .unwrap_or_default();
        h.write(&described);
        for set in [self.scene.object(), self.scene.proxies()] {
            for p in &set.mesh().positions {
                for v in p.to_array() {
                    h.write(&v.to_le_bytes());
                }
            }
        }
        h.0
    }
}

/// FNV-1a, 64-bit: a tiny stable hash (std's hashers may change between Rust releases).
struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}
