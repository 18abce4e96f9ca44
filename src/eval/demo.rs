//! What `relight demo` measures and reports, apart from its command line and its files: which
//! frames are scored, what it tallies per frame, the contact sheet and the report.

use crate::bundle::Bundle;
use serde_json::json;

/// What the demo measured over its frames.
#[derive(Default)]
pub struct Tally {
    /// Each frame's blend, milliseconds.
    pub blend_ms: Vec<f64>,
    /// Each frame's composite, milliseconds.
    pub composite_ms: Vec<f64>,
    /// Each frame's sources blended.
    pub kept_counts: Vec<f64>,
    /// Each frame's declared error bound.
    pub declared: Vec<f64>,
    /// (segment, method, frames, relative RMSE).
    pub accuracy: Vec<(String, String, usize, f64)>,
    /// camera | composite | truth of each scored frame.
    pub sheet_rows: Vec<[Vec<u8>; 3]>,
}

/// The frames scored against the truth renderer: on the day two sunny frames (one under the
/// passing cloud) and two overcast ones, then more evenly; else evenly.
pub fn scored_frames(sky: &str, scored: usize, frames: usize) -> Vec<usize> {
    if sky == "day" {
        let mut s: Vec<usize> = [0.1, 0.3, 0.8, 0.95]
            .iter()
            .map(|t| ((t * (frames - 1) as f64).round() as usize).min(frames - 1))
            .collect();
        s.truncate(scored);
        s.dedup();
        s
    } else {
        (0..scored.min(frames))
            .map(|k| k * frames / scored.max(1))
            .collect()
    }
}

/// The median of `v` (sorted in place); 0 when empty.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The contact sheet of `rows` (camera | composite | truth, each `w × h` sRGB bytes), as its
/// width, height and bytes.
pub fn contact_sheet(w: u32, h: u32, rows: &[[Vec<u8>; 3]]) -> (u32, u32, Vec<u8>) {
    let (w, h) = (w as usize, h as usize);
    let mut sheet = vec![0u8; 3 * 3 * w * h * rows.len()];
    for (r, row) in rows.iter().enumerate() {
        for (c, img) in row.iter().enumerate() {
            for y in 0..h {
                let src = &img[3 * y * w..3 * (y + 1) * w];
                let o = 3 * ((r * h + y) * 3 * w + c * w);
                sheet[o..o + 3 * w].copy_from_slice(src);
            }
        }
    }
    ((3 * w) as u32, (h * rows.len()) as u32, sheet)
}

/// The demo's report of a run of `frames` on `bundle` under `sky`: the mean error per (segment,
/// method) over the scored frames, the medians of the blend's and the composite's times.
pub fn report(
    bundle: &Bundle,
    frames: usize,
    t: &mut Tally,
    sky: &str,
    light_source: &str,
    truth_cells: u32,
) -> serde_json::Value {
    let accuracy = &t.accuracy;
    // Mean error per (segment, method) over the scored frames.
    let mut rows = Vec::new();
    for segment in ["sunny", "overcast"] {
        for method in ["full", "pruned", "cut", "pruned+sun", "cut+sun"] {
            let hits: Vec<&(String, String, usize, f64)> = accuracy
                .iter()
                .filter(|a| a.0 == segment && a.1 == method)
                .collect();
            if hits.is_empty() {
                continue;
            }
            let e = hits.iter().map(|a| a.3).sum::<f64>() / hits.len() as f64;
            let k = hits.iter().map(|a| a.2 as f64).sum::<f64>() / hits.len() as f64;
            rows.push(json!({
                "segment": segment,
                "method": method,
                "kept": k,
                "rel_rmse_vs_truth": e,
                "scored_frames": hits.len(),
            }));
        }
    }
    json!({
        "frames": frames,
        "sources": bundle.sources(),
        "sky": sky,
        "light_source": light_source,
        "kept_mean": t.kept_counts.iter().sum::<f64>() / t.kept_counts.len().max(1) as f64,
        "blend_ms_p50": median(&mut t.blend_ms),
        "composite_ms_p50": median(&mut t.composite_ms),
        "truth_cells": truth_cells,
        "accuracy": rows,
        "bundle_bytes": bundle.bytes(),
        "threads": rayon::current_num_threads(),
    })
}
