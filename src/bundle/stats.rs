//! What `relight inspect` prints of a bundle: sizes, storage, region and plane statistics, as one
//! JSON object (also written beside every cached bundle as `.inspect.json`).

use super::{Bundle, Plane, PlaneSet};
use serde_json::json;

/// The bundle's description, as `relight inspect` prints it.
pub fn describe(b: &Bundle) -> serde_json::Value {
    let h = b.header();
    let (w, ht) = (u64::from(h.width), u64::from(h.height));
    let cells = b.sources() as u64;
    // Dense f32 RGB full frames of O and S, the paper's storage.
    let dense = 2 * cells * w * ht * 3 * 4;
    let spread = b.dome().spread();
    let sets = [
        ("object", PlaneSet::Object),
        ("unshadowed", PlaneSet::Unshadowed),
        ("shadow", PlaneSet::Shadow),
    ];
    let planes: serde_json::Map<String, serde_json::Value> = sets
        .iter()
        .map(|(name, set)| {
            let tiles = b.set_layout(*set).tiles.len();
            let (mut zero, mut constant, mut dense) = (0u64, 0u64, 0u64);
            for t in 0..tiles {
                for i in 0..b.planes() {
                    match b.plane(*set, t, i) {
                        Plane::Zero => zero += 1,
                        Plane::Constant(_) => constant += 1,
                        _ => dense += 1,
                    }
                }
            }
            let v = json!({
                "tiles": tiles,
                "zero": zero,
                "constant": constant,
                "dense": dense,
                "stored_bytes": b.stored_bytes(*set),
            });
            (name.to_string(), v)
        })
        .collect();
    // A nested bundle: both levels, and the plane bytes each stores.
    let levels = b.nested().map(|nd| {
        let (nc, nf) = (nd.coarse().len(), nd.fine().len());
        let (mut coarse, mut fine, mut bounce) = (0u64, 0u64, 0u64);
        for (_, set) in &sets {
            for t in 0..b.set_layout(*set).tiles.len() {
                for i in 0..b.planes() {
                    // A plane sharing the values of its source's previous plane (white light in
                    // RGB transport) stores nothing of its own.
                    let shared = i % b.channels() != 0
                        && matches!(b.plane_ref(*set, t, i), super::PlaneRef::Dense { .. })
                        && b.plane_ref(*set, t, i) == b.plane_ref(*set, t, i - 1);
                    let bytes = if shared {
                        0
                    } else {
                        b.plane(*set, t, i).bytes() as u64
                    };
                    match i / b.channels() {
                        s if s < nc => coarse += bytes,
                        s if s < nc + nf => fine += bytes,
                        _ => bounce += bytes,
                    }
                }
            }
        }
        json!({
            "coarse_cells": nc,
            "fine_cells": nf,
            "split": nd.split(),
            "coarse_plane_bytes": coarse,
            "fine_plane_bytes": fine,
            "bounce_sources": b.bounce_sources().map_or(0, |r| r.len()),
            "bounce_plane_bytes": bounce,
            "bounce_basis_residual": b.bounce_basis().map(|x| x.residual),
        })
    });
    json!({
        "path": b.path().display().to_string(),
        "levels": levels,
        "sources": b.sources(),
        "channels": b.channels(),
        "width": h.width,
        "height": h.height,
        "region_pixels": h.object_pixels + h.influence_pixels,
        "blend_bytes_all_cells": b.stored_bytes(PlaneSet::Object)
            + b.stored_bytes(PlaneSet::Unshadowed)
            + b.stored_bytes(PlaneSet::Shadow),
        "object_pixels": h.object_pixels,
        "influence_pixels": h.influence_pixels,
        "region_fraction": f64::from(h.object_pixels + h.influence_pixels) / (w * ht) as f64,
        "bytes": b.bytes(),
        "dense_f32_rgb_bytes": dense,
        "dense_over_bundle": dense as f64 / b.bytes() as f64,
        "precision": b.meta().bake["precision"],
        "tile": [h.block_width, h.block_height],
        "planes": planes,
        "strata": b.meta().bake["strata"],
        "seed": b.meta().bake["seed"],
        "rays": b.meta().rays,
        "bake_seconds": h.bake_seconds,
        "scene_hash": format!("{:016x}", h.scene_hash),
        "dome": {
            "domain": b.dome().spec().domain,
            "rings": b.meta().rings,
            "cell_sr_min": spread.min_sr,
            "cell_sr_max": spread.max_sr,
            "total_sr": spread.total_sr,
            "max_aspect": spread.max_aspect,
        },
        "writer": b.meta().writer,
    })
}
