//! A room as near sources, from a Wavefront OBJ file: each triangle a [`Patch`], named by its
//! object or group, its radiance the emission `Ke` of its material (the `.mtl` file the OBJ names).
//!
//! A live run measures every patch's radiance from the probe ([`super::RadianceMap`]): the
//! geometry is what the file gives. The emission is for the synthetic camera and probe of a
//! pipeline (`pipelines/room-near.toml`), which render the room as it glows; a scanned room
//! without materials loads with every patch dark.

use super::Patch;
use glam::DVec3;
use std::path::{Path, PathBuf};

/// The most patches a room may have: the map solves a dense `n × n` system once and keeps its
/// factor (1024² f64 is 8 MB) and the bake traces every patch for every pixel of the region.
pub const MAX_PATCHES: usize = 1024;

/// An object glowing this many times the room's mean luminance is a lamp ([`Room::lamps`]).
pub const LAMP_FACTOR: f64 = 10.0;

/// A triangle smaller than this (m²) is a modelling slip (a degenerate face), not a source.
const MIN_AREA: f64 = 1e-8;

/// A room's patches and, per patch, the name of the OBJ object or group it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    /// The patches, in the file's order.
    pub patches: Vec<Patch>,
    /// Per patch, its object's name (`o` or `g`; `unnamed` without one).
    pub names: Vec<String>,
}

/// Why a room file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RoomError {
    /// The file cannot be read or parsed.
    #[error("room mesh {path}: {why}")]
    Load {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The file cannot be written.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

impl Room {
    /// The room of `path` (an OBJ file, its materials from the `.mtl` it names).
    ///
    /// # Errors
    /// [`RoomError::Load`] naming the file and what is wrong: not a regular file or too large, not
    /// an OBJ, no triangles, more than [`MAX_PATCHES`], a coordinate or emission that is not a
    /// finite number (a negative emission too), a degenerate triangle (by its number).
    pub fn load(path: &Path) -> Result<Self, RoomError> {
        let refuse = |why: String| RoomError::Load {
            path: path.to_path_buf(),
            why,
        };
        let (models, materials) = crate::scene::open_obj(path).map_err(refuse)?;
        // A missing or broken .mtl is an error only if a face uses a material.
        let materials = materials.unwrap_or_default();
        let mut room = Room {
            patches: Vec::new(),
            names: Vec::new(),
        };
        for model in &models {
            let mesh = &model.mesh;
            let emission = match mesh.material_id {
                Some(m) => {
                    let mat = materials.get(m).ok_or_else(|| {
                        refuse(format!(
                            "object {:?} uses material {m}, which its .mtl file does not hold \
                             (is the .mtl beside the OBJ?)",
                            model.name
                        ))
                    })?;
                    let e = mat.emissive.unwrap_or([0.0; 3]);
                    let e = DVec3::new(e[0].into(), e[1].into(), e[2].into());
                    if !e.is_finite() || e.min_element() < 0.0 {
                        return Err(refuse(format!(
                            "material {:?}: Ke {e}: expected three finite radiances ≥ 0",
                            mat.name
                        )));
                    }
                    e
                }
                None => DVec3::ZERO,
            };
            let at = |i: u32| {
                let k = 3 * i as usize;
                mesh.positions
                    .get(k..k + 3)
                    .map(|p| DVec3::new(p[0].into(), p[1].into(), p[2].into()))
            };
            for t in mesh.indices.chunks_exact(3) {
                let n = room.patches.len() + 1;
                let corners = [at(t[0]), at(t[1]), at(t[2])];
                let [Some(a), Some(b), Some(c)] = corners else {
                    return Err(refuse(format!(
                        "triangle {n}: a vertex index beyond the file's"
                    )));
                };
                if ![a, b, c].iter().all(|v| v.is_finite()) {
                    return Err(refuse(format!("triangle {n}: a coordinate is not finite")));
                }
                let patch = Patch::new(a, b, c, emission);
                if patch.area() < MIN_AREA {
                    return Err(refuse(format!(
                        "triangle {n} (of {:?}) has area {:.1e} m²: expected a real face, not a \
                         degenerate one",
                        model.name,
                        patch.area()
                    )));
                }
                if room.patches.len() == MAX_PATCHES {
                    return Err(refuse(format!(
                        "more than {MAX_PATCHES} triangles: merge the dim walls' faces (the map \
                         solves one unknown per triangle)"
                    )));
                }
                room.patches.push(patch);
                room.names.push(if model.name.is_empty() {
                    "unnamed".into()
                } else {
                    model.name.clone()
                });
            }
        }
        if room.patches.is_empty() {
            return Err(refuse("no triangles: expected a room mesh".into()));
        }
        Ok(room)
    }

    /// Write the room as `obj` and its materials (one per object, its `Ke` the object's first
    /// patch's radiance) as the `.mtl` beside it.
    ///
    /// # Errors
    /// [`RoomError::Write`] naming the file.
    pub fn write(&self, obj: &Path) -> Result<(), RoomError> {
        use std::fmt::Write as _;
        let mtl = obj.with_extension("mtl");
        let mtl_name = mtl
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into());
        let (mut o, mut m) = (format!("mtllib {mtl_name}\n"), String::new());
        let mut last: Option<&str> = None;
        let mut v = 0;
        for (p, name) in self.patches.iter().zip(&self.names) {
            if last != Some(name) {
                let _ = writeln!(o, "o {name}\nusemtl {name}");
                let e = p.radiance;
                let _ = writeln!(m, "newmtl {name}\nKd 0 0 0\nKe {} {} {}\n", e.x, e.y, e.z);
                last = Some(name);
            }
            for c in p.corners {
                let _ = writeln!(o, "v {} {} {}", c.x, c.y, c.z);
            }
            let _ = writeln!(o, "f {} {} {}", v + 1, v + 2, v + 3);
            v += 3;
        }
        for (path, text) in [(obj.to_path_buf(), o), (mtl, m)] {
            std::fs::write(&path, text).map_err(|source| RoomError::Write { path, source })?;
        }
        Ok(())
    }

    /// The patches of each object (by name), in the order of their first patch.
    pub fn groups(&self) -> Vec<Vec<usize>> {
        let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
        for (i, name) in self.names.iter().enumerate() {
            match groups.iter_mut().find(|(n, _)| n == name) {
                Some((_, g)) => g.push(i),
                None => groups.push((name.clone(), vec![i])),
            }
        }
        groups.into_iter().map(|(_, g)| g).collect()
    }

    /// The patches whose object glows brighter than `factor` times the room's area-weighted mean
    /// luminance (its lamps), grouped by object name, in the order of their first patch.
    pub fn lamps(&self, factor: f64) -> Vec<Vec<usize>> {
        let lum = |p: &Patch| crate::color::luminance(p.radiance.as_vec3()) as f64;
        let area: f64 = self.patches.iter().map(Patch::area).sum();
        let mean = self.patches.iter().map(|p| lum(p) * p.area()).sum::<f64>() / area.max(1e-12);
        let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
        for (i, (p, name)) in self.patches.iter().zip(&self.names).enumerate() {
            if lum(p) <= factor * mean || mean <= 0.0 {
                continue;
            }
            match groups.iter_mut().find(|(n, _)| n == name) {
                Some((_, g)) => g.push(i),
                None => groups.push((name.clone(), vec![i])),
            }
        }
        groups.into_iter().map(|(_, g)| g).collect()
    }
}
