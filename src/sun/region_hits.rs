//! Where each pixel of a bundle's region looks: found once per trace, shared by a disk's direct
//! frames (`frames.rs`) and its bounced light (`bounced.rs`), and a near source's frames
//! ([`crate::near::NearFrames`]).

use crate::bundle::Bundle;
use crate::scene::{Camera, Scene, SurfacePoint};
use glam::DVec2;
use rayon::prelude::*;

/// The surface point each pixel of a bundle's region sees through the camera (`None`: its ray
/// hits nothing), in the region's storage order: what a disk's direct and bounced frames are
/// both computed at, found once.
pub struct RegionHits {
    /// Object pixels.
    pub object: Vec<Option<SurfacePoint>>,
    /// Influence pixels.
    pub influence: Vec<Option<SurfacePoint>>,
}

impl RegionHits {
    /// The surface points of `bundle`'s region as `camera` sees `scene` (the object included).
    pub fn new(camera: &Camera, scene: &Scene, bundle: &Bundle) -> Self {
        let origin = camera.position.as_vec3();
        let w = camera.size().0;
        let hit = |&pixel: &u32| {
            let centre = DVec2::new(f64::from(pixel % w) + 0.5, f64::from(pixel / w) + 0.5);
            camera
                .ray(centre)
                .and_then(|dir| scene.intersect(origin, dir, true))
        };
        let region = bundle.region();
        Self {
            object: region.object.pixels.par_iter().map(hit).collect(),
            influence: region.influence.pixels.par_iter().map(hit).collect(),
        }
    }
}
