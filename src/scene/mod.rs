//! The scene model: the real scene's proxy geometry (a ground plane and optional occluder meshes), the
//! virtual object, their materials (Lambertian; object parts may add a glossy lobe, [`brdf`]), and
//! ray casting against them.
//!
//! Scene frame: right-handed, z up, metres. The ground is the plane `z = height`.

pub mod brdf;
mod camera;
mod material;
mod mesh;
pub mod occluder;
mod tracer;
mod visibility;

pub use crate::color::{linear_to_srgb, srgb_to_linear};
pub use brdf::{Specular, SpecularSpec, reflectance};
pub use camera::{Camera, CameraSpec, PoseSpec};
pub use material::{Material, MaterialError, MaterialSpec};
pub use mesh::{
    Mesh, MeshError, ObjContents, ShapeSpec, TorusFrame, cuboid, cylinder, load_obj, open_obj,
    sphere, torus, write_obj,
};
pub use occluder::{PartFrom, PartOccluder};
pub use tracer::{PartMask, RAY_EPSILON, SetFrom, SetHit, Sphere, TriangleSet, plane_hit};
pub use visibility::{Cone, DirectionBox, OccluderCones};

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The ground plane of the real scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundSpec {
    /// Height of the plane, metres. Default 0.
    #[serde(default)]
    pub height: f32,
    /// Half extent along x and y around the origin, metres; absent for an unbounded plane.
    #[serde(default)]
    pub half_size: Option<[f32; 2]>,
    /// Its albedo (only the composite's ratio uses it, where it cancels; the truth renderer and
    /// synthetic camera frames show it).
    pub material: MaterialSpec,
}

/// One mesh entry (part of the virtual object, or a proxy of a real occluder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// A name for messages and exports.
    #[serde(default)]
    pub name: Option<String>,
    /// The geometry, in its own frame.
    pub shape: ShapeSpec,
    /// Scale along the part's own axes. Default `[1, 1, 1]`.
    #[serde(default)]
    pub scale: Option<[f32; 3]>,
    /// Rotation, degrees about x, then y, then z (`R = Rz·Ry·Rx`).
    #[serde(default)]
    pub rotation_deg: Option<[f32; 3]>,
    /// Position of the part's origin in the scene, metres.
    #[serde(default)]
    pub position: Option<[f32; 3]>,
    /// Material.
    pub material: MaterialSpec,
    /// A glossy lobe on top of the material's albedo (object parts only): the truth renderer and
    /// the simulated rig shade it; a bundle cannot hold it (see `[object] harmonics`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub specular: Option<SpecularSpec>,
}

/// The scene section of a pipeline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// The real ground.
    pub ground: GroundSpec,
    /// The virtual object, as one or more parts.
    pub object: Vec<PartSpec>,
    /// Proxies of real occluders (they cast shadows and receive the object's).
    #[serde(default)]
    pub proxy: Vec<PartSpec>,
}

/// Errors building the scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A mesh is invalid.
    #[error("{origin}: {source}")]
    Mesh {
        /// The pipeline file.
        origin: String,
        /// What is wrong.
        source: MeshError,
    },
    /// A material is invalid.
    #[error("{origin}: {part}: {source}")]
    Material {
        /// The pipeline file.
        origin: String,
        /// Which part.
        part: String,
        /// What is wrong.
        source: MaterialError,
    },
    /// A transform is invalid.
    #[error("{origin}: {part}: {why}")]
    Transform {
        /// The pipeline file.
        origin: String,
        /// Which part.
        part: String,
        /// What is wrong.
        why: String,
    },
    /// There is no virtual object.
    #[error("{origin}: the scene has no [[scene.object]] part; nothing to put into the video")]
    NoObject {
        /// The pipeline file.
        origin: String,
    },
}

/// What a primary or shadow ray can hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceKind {
    /// The ground plane.
    Ground,
    /// Proxy part `i` (a real occluder).
    Proxy(u32),
    /// Virtual object part `i`.
    Object(u32),
}

/// A point on a surface, as seen by a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Scene position.
    pub position: Vec3,
    /// Unit shading normal, facing the ray's origin.
    pub normal: Vec3,
    /// Unit geometric normal, facing the ray's origin (for offsets).
    pub geometric_normal: Vec3,
    /// Linear RGB albedo.
    pub albedo: Vec3,
    /// The glossy lobe of an object part that has one.
    pub specular: Option<Specular>,
    /// What was hit.
    pub kind: SurfaceKind,
    /// Ray parameter.
    pub t: f32,
}

impl SurfacePoint {
    /// Origin for rays leaving the surface on its visible side.
    pub fn ray_origin(&self) -> Vec3 {
        self.position + self.geometric_normal * RAY_EPSILON
    }
}

/// The scene's shadow-ray tests prepared for one origin ([`Scene::rays_from`]).
#[derive(Debug, Clone)]
pub struct RaysFrom<'a> {
    scene: &'a Scene,
    origin: Vec3,
    proxies: SetFrom<'a>,
    /// The object's parts.
    pub object: SetFrom<'a>,
}

impl RaysFrom<'_> {
    /// [`Scene::blocked_by_real`] from the prepared origin.
    pub fn blocked_by_real(&self, dir: Vec3) -> bool {
        self.scene.ground_hit(self.origin, dir).is_some() || self.proxies.occludes(dir)
    }
}

/// The loaded scene.
#[derive(Debug, Clone)]
pub struct Scene {
    ground_height: f32,
    ground_half_size: Option<[f32; 2]>,
    ground_material: Material,
    object: TriangleSet,
    object_materials: Vec<Material>,
    object_specular: Vec<Option<Specular>>,
    proxies: TriangleSet,
    proxy_materials: Vec<Material>,
    object_convex: Vec<bool>,
    proxy_convex: Vec<bool>,
    names: Vec<String>,
}

/// Meshes, materials and names of a list of parts.
type Parts = (Vec<Mesh>, Vec<Material>, Vec<String>);

fn build_parts(
    parts: &[PartSpec],
    base: &Path,
    origin: &str,
    prefix: &str,
) -> Result<Parts, SceneError> {
    let mut meshes = Vec::new();
    let mut materials = Vec::new();
    let mut names = Vec::new();
    for (i, part) in parts.iter().enumerate() {
        let name = part.name.clone().unwrap_or_else(|| format!("{prefix}{i}"));
        let mut mesh = part
            .shape
            .build(base, &name)
            .map_err(|source| SceneError::Mesh {
                origin: origin.into(),
                source,
            })?;
        let scale = Vec3::from(part.scale.unwrap_or([1.0; 3]));
        let rot = part.rotation_deg.unwrap_or([0.0; 3]);
        let position = Vec3::from(part.position.unwrap_or([0.0; 3]));
        let valid = scale.is_finite()
            && scale.min_element() > 0.0
            && rot.iter().all(|r| r.is_finite())
            && position.is_finite();
        if !valid {
            return Err(SceneError::Transform {
                origin: origin.into(),
                part: name,
                why: format!(
                    "scale must be positive and everything finite, got scale {scale:?}, rotation {rot:?}, position {position:?}"
                ),
            });
        }
        let rotation = Mat3::from_rotation_z(rot[2].to_radians())
            * Mat3::from_rotation_y(rot[1].to_radians())
            * Mat3::from_rotation_x(rot[0].to_radians());
        mesh.transform(scale, rotation, position);
        let material = part
            .material
            .build(base)
            .map_err(|source| SceneError::Material {
                origin: origin.into(),
                part: name.clone(),
                source,
            })?;
        meshes.push(mesh);
        materials.push(material);
        names.push(name);
    }
    Ok((meshes, materials, names))
}

impl Scene {
    /// Build the scene; `origin` is the pipeline file (relative paths and messages).
    ///
    /// # Errors
    /// [`SceneError`] naming the file, the part and what is wrong.
    pub fn build(spec: &SceneSpec, origin: &Path) -> Result<Self, SceneError> {
        let base = origin.parent().unwrap_or(Path::new("."));
        let o = origin.display().to_string();
        if spec.object.is_empty() {
            return Err(SceneError::NoObject { origin: o });
        }
        let (object_meshes, object_materials, mut names) =
            build_parts(&spec.object, base, &o, "object")?;
        let (proxy_meshes, proxy_materials, proxy_names) =
            build_parts(&spec.proxy, base, &o, "proxy")?;
        if let Some((i, _)) = spec
            .proxy
            .iter()
            .enumerate()
            .find(|(_, p)| p.specular.is_some())
        {
            return Err(SceneError::Material {
                origin: o,
                part: proxy_names[i].clone(),
                source: MaterialError::Specular(
                    "a proxy stands for a real surface, which the camera films: only \
                     [[scene.object]] parts take a specular lobe"
                        .into(),
                ),
            });
        }
        let mut object_specular = Vec::new();
        for (part, name) in spec.object.iter().zip(&names) {
            object_specular.push(
                part.specular
                    .as_ref()
                    .map(SpecularSpec::build)
                    .transpose()
                    .map_err(|why| SceneError::Material {
                        origin: o.clone(),
                        part: name.clone(),
                        source: MaterialError::Specular(why),
                    })?,
            );
        }
        names.extend(proxy_names);
        let ground_material =
            spec.ground
                .material
                .build(base)
                .map_err(|source| SceneError::Material {
                    origin: o.clone(),
                    part: "ground".into(),
                    source,
                })?;
        if !spec.ground.height.is_finite()
            || spec.ground.half_size.is_some_and(|h| {
                !(h[0] > 0.0 && h[1] > 0.0 && h[0].is_finite() && h[1].is_finite())
            })
        {
            return Err(SceneError::Transform {
                origin: o,
                part: "ground".into(),
                why: "height must be finite and half_size positive".into(),
            });
        }
        Ok(Self {
            ground_height: spec.ground.height,
            ground_half_size: spec.ground.half_size,
            ground_material,
            object: TriangleSet::new(&object_meshes),
            object_materials,
            object_specular,
            proxies: TriangleSet::new(&proxy_meshes),
            proxy_materials,
            object_convex: spec.object.iter().map(|p| p.shape.is_convex()).collect(),
            proxy_convex: spec.proxy.iter().map(|p| p.shape.is_convex()).collect(),
            names,
        })
    }

    /// Whether some object part has a glossy lobe.
    pub fn is_glossy(&self) -> bool {
        self.glossy_part().is_some()
    }

    /// The name of the first object part with a glossy lobe.
    pub fn glossy_part(&self) -> Option<&str> {
        self.object_specular
            .iter()
            .position(Option::is_some)
            .map(|i| self.names[i].as_str())
    }

    /// The same scene with every glossy lobe taken off (each part keeps its albedo): what a bake
    /// of a harmonic-image object's shadows needs.
    pub fn without_specular(&self) -> Self {
        let mut s = self.clone();
        s.object_specular.iter_mut().for_each(|l| *l = None);
        s
    }

    /// The virtual object's triangles.
    pub fn object(&self) -> &TriangleSet {
        &self.object
    }

    /// The proxies' triangles.
    pub fn proxies(&self) -> &TriangleSet {
        &self.proxies
    }

    /// Part names: object parts first, then proxies.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Ground height and half size.
    pub fn ground(&self) -> (f32, Option<[f32; 2]>) {
        (self.ground_height, self.ground_half_size)
    }

    fn ground_hit(&self, origin: Vec3, dir: Vec3) -> Option<f32> {
        let t = plane_hit(origin, dir, self.ground_height)?;
        let p = origin + dir * t;
        match self.ground_half_size {
            Some([hx, hy]) if p.x.abs() > hx || p.y.abs() > hy => None,
            _ => Some(t),
        }
    }

    /// Closest surface along the ray, with or without the virtual object.
    pub fn intersect(&self, origin: Vec3, dir: Vec3, with_object: bool) -> Option<SurfacePoint> {
        let mut best: Option<(f32, SurfaceKind, Vec3, Vec3)> = self
            .ground_hit(origin, dir)
            .map(|t| (t, SurfaceKind::Ground, Vec3::Z, Vec3::Z));
        let t_max = best.map_or(f32::INFINITY, |b| b.0);
        if let Some(h) = self.proxies.closest(origin, dir, t_max) {
            best = Some((
                h.t,
                SurfaceKind::Proxy(h.part),
                h.shading_normal,
                h.geometric_normal,
            ));
        }
        if with_object {
            let t_max = best.map_or(f32::INFINITY, |b| b.0);
            if let Some(h) = self.object.closest(origin, dir, t_max) {
                best = Some((
                    h.t,
                    SurfaceKind::Object(h.part),
                    h.shading_normal,
                    h.geometric_normal,
                ));
            }
        }
        let (t, kind, n, ng) = best?;
        let position = origin + dir * t;
        // Face the normals towards the viewer.
        let flip = if ng.dot(dir) > 0.0 { -1.0 } else { 1.0 };
        let (ng, mut n) = (ng * flip, n * flip);
        if n.dot(ng) <= 0.0 {
            n = ng;
        }
        let albedo = match kind {
            SurfaceKind::Ground => self.ground_material.albedo_at(position),
            SurfaceKind::Proxy(i) => self.proxy_materials[i as usize].albedo_at(position),
            SurfaceKind::Object(i) => self.object_materials[i as usize].albedo_at(position),
        };
        let specular = match kind {
            SurfaceKind::Object(i) => self.object_specular[i as usize],
            _ => None,
        };
        Some(SurfacePoint {
            position,
            normal: n,
            geometric_normal: ng,
            albedo,
            specular,
            kind,
            t,
        })
    }

    /// Whether distant light from unit direction `dir` is blocked at `origin` by the real scene
    /// (ground and proxies) — the visibility used for `S_i`.
    pub fn blocked_by_real(&self, origin: Vec3, dir: Vec3) -> bool {
        self.ground_hit(origin, dir).is_some() || self.proxies.occludes(origin, dir)
    }

    /// The shadow-ray tests of the real scene and of the object, prepared for rays leaving
    /// `origin` (one surface point's rays): [`blocked_by_real`](Self::blocked_by_real) and the
    /// object's [`TriangleSet::occludes_parts`], answered the same.
    pub fn rays_from(&self, origin: Vec3) -> RaysFrom<'_> {
        RaysFrom {
            scene: self,
            origin,
            proxies: self.proxies.from_origin(origin),
            object: self.object.from_origin(origin),
        }
    }

    /// Whether the real scene (ground, proxies) blocks the segment `origin + t·dir`,
    /// `t ∈ (0, t_max)`: the visibility of a near source's point at distance `t_max`
    /// ([`crate::near`]).
    pub fn blocked_by_real_within(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        self.ground_hit(origin, dir).is_some_and(|t| t < t_max)
            || self.proxies.closest(origin, dir, t_max).is_some()
    }

    /// Whether the virtual object blocks the segment `origin + t·dir`, `t ∈ (0, t_max)`.
    pub fn blocked_by_object_within(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        self.object.closest(origin, dir, t_max).is_some()
    }

    /// Whether the virtual object blocks direction `dir` at `origin` (the extra term in `O_i`).
    pub fn blocked_by_object(&self, origin: Vec3, dir: Vec3) -> bool {
        self.object.occludes(origin, dir)
    }
}
