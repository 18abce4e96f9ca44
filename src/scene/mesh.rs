//! Triangle meshes: procedural shapes (so the demo needs no asset) and OBJ files.

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::f32::consts::{PI, TAU};
use std::path::{Path, PathBuf};

/// An indexed triangle mesh with per-vertex normals.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals (same length as `positions`).
    pub normals: Vec<Vec3>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// The torus the mesh tessellates, when it is one ([`torus`]): shadow rays use it to settle
    /// most rays without the triangles ([`crate::scene::occluder`]).
    pub torus: Option<TorusFrame>,
}

/// A torus: the points at distance `minor` from the circle of radius `major` about `axis`
/// through `centre`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorusFrame {
    /// Centre.
    pub centre: Vec3,
    /// Unit axis.
    pub axis: Vec3,
    /// Radius of the core circle.
    pub major: f32,
    /// Radius of the tube.
    pub minor: f32,
}

/// A shape as written in the pipeline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum ShapeSpec {
    /// A UV sphere centred at the origin.
    Sphere {
        /// Radius, metres.
        radius: f32,
        /// Segments around (rings are half as many). Default 48.
        #[serde(default)]
        segments: Option<u32>,
    },
    /// An axis-aligned box centred at the origin.
    Box {
        /// Full size along x, y, z, metres.
        size: [f32; 3],
    },
    /// A closed cylinder along z, centred at the origin.
    Cylinder {
        /// Radius, metres.
        radius: f32,
        /// Height, metres.
        height: f32,
        /// Segments around. Default 32.
        #[serde(default)]
        segments: Option<u32>,
    },
    /// A torus around the z axis, centred at the origin.
    Torus {
        /// Distance from the centre to the tube's centre, metres.
        major_radius: f32,
        /// Tube radius, metres.
        minor_radius: f32,
        /// Segments around the ring. Default 64 (and half as many around the tube).
        #[serde(default)]
        segments: Option<u32>,
    },
    /// A Wavefront OBJ file, relative to the pipeline file.
    Obj {
        /// The file.
        path: PathBuf,
    },
}

/// Errors making a mesh.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The OBJ file could not be loaded.
    #[error("cannot load mesh {path}: {why}")]
    Load {
        /// The file.
        path: PathBuf,
        /// The loader's message.
        why: String,
    },
    /// The mesh has no faces.
    #[error("mesh {name} has no faces")]
    NoFaces {
        /// Which mesh.
        name: String,
    },
    /// A vertex is NaN or infinite.
    #[error("mesh {name}: vertex {index} is not finite: {value:?}")]
    NonFinite {
        /// Which mesh.
        name: String,
        /// Vertex index.
        index: usize,
        /// Its value.
        value: [f32; 3],
    },
    /// A shape parameter is out of range.
    #[error("shape {name}: {why}")]
    BadShape {
        /// Which mesh.
        name: String,
        /// What is wrong.
        why: String,
    },
}

impl ShapeSpec {
    /// Whether the shape is convex, so that no ray leaving its surface outwards can hit it again.
    pub fn is_convex(&self) -> bool {
        matches!(
            self,
            ShapeSpec::Sphere { .. } | ShapeSpec::Box { .. } | ShapeSpec::Cylinder { .. }
        )
    }

    /// Build the mesh, reading OBJ paths relative to `base`.
    ///
    /// # Errors
    /// [`MeshError`] for unreadable files, empty meshes, NaN vertices or bad parameters.
    pub fn build(&self, base: &Path, name: &str) -> Result<Mesh, MeshError> {
        let bad = |why: String| MeshError::BadShape {
            name: name.to_string(),
            why,
        };
        let positive = |v: f32, what: &str| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(bad(format!("{what} must be positive, got {v}")))
            }
        };
        let mesh = match self {
            ShapeSpec::Sphere { radius, segments } => {
                positive(*radius, "radius")?;
                sphere(*radius, segments.unwrap_or(48).max(6))
            }
            ShapeSpec::Box { size } => {
                for (v, axis) in size.iter().zip(["x", "y", "z"]) {
                    positive(*v, &format!("size.{axis}"))?;
                }
                cuboid(Vec3::from(*size))
            }
            ShapeSpec::Cylinder {
                radius,
                height,
                segments,
            } => {
                positive(*radius, "radius")?;
                positive(*height, "height")?;
                cylinder(*radius, *height, segments.unwrap_or(32).max(3))
            }
            ShapeSpec::Torus {
                major_radius,
                minor_radius,
                segments,
            } => {
                positive(*major_radius, "major_radius")?;
                positive(*minor_radius, "minor_radius")?;
                torus(*major_radius, *minor_radius, segments.unwrap_or(64).max(6))
            }
            ShapeSpec::Obj { path } => load_obj(&base.join(path))?,
        };
        mesh.validate(name)?;
        Ok(mesh)
    }
}

impl Mesh {
    /// Check that the mesh has faces and finite vertices.
    ///
    /// # Errors
    /// [`MeshError::NoFaces`] or [`MeshError::NonFinite`].
    pub fn validate(&self, name: &str) -> Result<(), MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::NoFaces { name: name.into() });
        }
        if let Some((index, p)) = self
            .positions
            .iter()
            .enumerate()
            .find(|(_, p)| !p.is_finite())
        {
            return Err(MeshError::NonFinite {
                name: name.into(),
                index,
                value: p.to_array(),
            });
        }
        Ok(())
    }

    /// Apply `p ↦ rotation·(scale ⊙ p) + translation` (normals rotated and renormalized).
    pub fn transform(&mut self, scale: Vec3, rotation: Mat3, translation: Vec3) {
        for p in &mut self.positions {
            *p = rotation * (*p * scale) + translation;
        }
        let inv_scale = Vec3::ONE / scale;
        for n in &mut self.normals {
            *n = (rotation * (*n * inv_scale)).normalize_or_zero();
        }
        // A torus stays one under a uniform scale only.
        let uniform = scale.max_element() - scale.min_element() <= 1e-6 * scale.max_element();
        self.torus = self.torus.filter(|_| uniform).map(|t| TorusFrame {
            centre: rotation * (t.centre * scale) + translation,
            axis: (rotation * t.axis).normalize(),
            major: t.major * scale.x,
            minor: t.minor * scale.x,
        });
    }

    /// Append `other`.
    pub fn append(&mut self, other: &Mesh) {
        self.torus = None;
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.normals.extend_from_slice(&other.normals);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    fn push_vertex(&mut self, p: Vec3, n: Vec3) -> u32 {
        self.positions.push(p);
        self.normals.push(n.normalize_or_zero());
        (self.positions.len() - 1) as u32
    }
}

/// UV sphere of `segments` around and `segments/2` rings, smooth normals.
pub fn sphere(radius: f32, segments: u32) -> Mesh {
    let rings = (segments / 2).max(3);
    let mut m = Mesh::default();
    for r in 0..=rings {
        let theta = PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let phi = TAU * s as f32 / segments as f32;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            m.push_vertex(n * radius, n);
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let (a, b, c, d) = (
                r * row + s,
                r * row + s + 1,
                (r + 1) * row + s,
                (r + 1) * row + s + 1,
            );
            if r != 0 {
                m.triangles.push([a, c, b]);
            }
            if r + 1 != rings {
                m.triangles.push([b, c, d]);
            }
        }
    }
    m
}

/// Box of the given full size, flat normals.
pub fn cuboid(size: Vec3) -> Mesh {
    let h = size * 0.5;
    let mut m = Mesh::default();
    let faces = [
        (Vec3::X, Vec3::Y, Vec3::Z),
        (Vec3::NEG_X, Vec3::NEG_Y, Vec3::Z),
        (Vec3::Y, Vec3::NEG_X, Vec3::Z),
        (Vec3::NEG_Y, Vec3::X, Vec3::Z),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::NEG_Z, Vec3::NEG_X, Vec3::Y),
    ];
    for (n, u, v) in faces {
        let c = n * h;
        let (du, dv) = (u * h, v * h);
        let i = m.push_vertex(c - du - dv, n);
        m.push_vertex(c + du - dv, n);
        m.push_vertex(c + du + dv, n);
        m.push_vertex(c - du + dv, n);
        m.triangles.push([i, i + 1, i + 2]);
        m.triangles.push([i, i + 2, i + 3]);
    }
    m
}

/// Closed cylinder along z: smooth side, flat caps.
pub fn cylinder(radius: f32, height: f32, segments: u32) -> Mesh {
    let mut m = Mesh::default();
    let hz = 0.5 * height;
    for s in 0..=segments {
        let phi = TAU * s as f32 / segments as f32;
        let n = Vec3::new(phi.cos(), phi.sin(), 0.0);
        m.push_vertex(n * radius - Vec3::Z * hz, n);
        m.push_vertex(n * radius + Vec3::Z * hz, n);
    }
    for s in 0..segments {
        let (a, b, c, d) = (2 * s, 2 * s + 1, 2 * s + 2, 2 * s + 3);
        m.triangles.push([a, c, b]);
        m.triangles.push([b, c, d]);
    }
    for (z, n) in [(hz, Vec3::Z), (-hz, Vec3::NEG_Z)] {
        let centre = m.push_vertex(Vec3::Z * z, n);
        let first = centre + 1;
        for s in 0..=segments {
            let phi = TAU * s as f32 / segments as f32;
            m.push_vertex(Vec3::new(radius * phi.cos(), radius * phi.sin(), z), n);
        }
        for s in 0..segments {
            let (a, b) = (first + s, first + s + 1);
            m.triangles.push(if z > 0.0 {
                [centre, a, b]
            } else {
                [centre, b, a]
            });
        }
    }
    m
}

/// Torus around z, smooth normals.
pub fn torus(major: f32, minor: f32, segments: u32) -> Mesh {
    let tube = (segments / 2).max(3);
    let mut m = Mesh::default();
    for s in 0..=segments {
        let phi = TAU * s as f32 / segments as f32;
        let radial = Vec3::new(phi.cos(), phi.sin(), 0.0);
        for t in 0..=tube {
            let psi = TAU * t as f32 / tube as f32;
            let n = radial * psi.cos() + Vec3::Z * psi.sin();
            m.push_vertex(radial * major + n * minor, n);
        }
    }
    let row = tube + 1;
    for s in 0..segments {
        for t in 0..tube {
            let (a, b, c, d) = (
                s * row + t,
                s * row + t + 1,
                (s + 1) * row + t,
                (s + 1) * row + t + 1,
            );
            m.triangles.push([a, c, b]);
            m.triangles.push([b, c, d]);
        }
    }
    m.torus = Some(TorusFrame {
        centre: Vec3::ZERO,
        axis: Vec3::Z,
        major,
        minor,
    });
    m
}

/// What an OBJ file holds as tobj reads it: its models, and its materials or why they failed.
pub type ObjContents = (
    Vec<tobj::Model>,
    Result<Vec<tobj::Material>, tobj::LoadError>,
);

/// Read an OBJ file as tobj does, triangulated, one index per vertex, after checking that it is
/// a regular file of at most [`crate::bounds::MAX_MESH_FILE`] bytes (`/dev/zero` or a pipe must
/// not make the load unbounded); the error says why, for the caller to name the file. The
/// materials are tobj's result: a missing `.mtl` matters only to a caller that uses one.
pub fn open_obj(path: &Path) -> Result<ObjContents, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file (a device, pipe or directory)".into());
    }
    if meta.len() > crate::bounds::MAX_MESH_FILE {
        return Err(format!(
            "is {} bytes, more than the {} allowed",
            meta.len(),
            crate::bounds::MAX_MESH_FILE
        ));
    }
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    tobj::load_obj(path, &options).map_err(|e| e.to_string())
}

/// Load a Wavefront OBJ file (all its models, triangulated). Faces without normals get flat ones.
///
/// # Errors
/// [`MeshError::Load`] naming the file.
pub fn load_obj(path: &Path) -> Result<Mesh, MeshError> {
    let (models, _) = open_obj(path).map_err(|why| MeshError::Load {
        path: path.to_path_buf(),
        why,
    })?;
    let mut out = Mesh::default();
    for model in models {
        let mesh = &model.mesh;
        let positions: Vec<Vec3> = mesh
            .positions
            .chunks_exact(3)
            .map(|p| Vec3::new(p[0], p[1], p[2]))
            .collect();
        let idx: Vec<[u32; 3]> = mesh
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        if let Some(bad) = idx
            .iter()
            .flatten()
            .find(|&&i| i as usize >= positions.len())
        {
            return Err(MeshError::Load {
                path: path.to_path_buf(),
                why: format!("face index {bad} beyond {} vertices", positions.len()),
            });
        }
        let mut part = Mesh::default();
        if mesh.normals.len() == mesh.positions.len() && !mesh.normals.is_empty() {
            part.positions = positions;
            part.normals = mesh
                .normals
                .chunks_exact(3)
                .map(|n| Vec3::new(n[0], n[1], n[2]).normalize_or_zero())
                .collect();
            part.triangles = idx;
        } else {
            for t in &idx {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                let n = (b - a).cross(c - a).normalize_or_zero();
                let i = part.push_vertex(a, n);
                part.push_vertex(b, n);
                part.push_vertex(c, n);
                part.triangles.push([i, i + 1, i + 2]);
            }
        }
        out.append(&part);
    }
    Ok(out)
}

/// Write `mesh` as an OBJ object named `name` to `w`, numbering vertices after `offset` earlier ones.
///
/// # Errors
/// Any write error.
pub fn write_obj(
    w: &mut impl std::io::Write,
    name: &str,
    mesh: &Mesh,
    offset: usize,
) -> std::io::Result<()> {
    writeln!(w, "o {name}")?;
    for p in &mesh.positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for n in &mesh.normals {
        writeln!(w, "vn {} {} {}", n.x, n.y, n.z)?;
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i as usize + 1 + offset);
        writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }
    Ok(())
}
