// The object pixels' bytes: encode(albedo · Σ r_i T°_i), four bytes per u32 word, in raster
// order, by the exact encoder's thresholds (the largest code whose threshold is at or below).

struct Params {
    object: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<storage, read> sums: array<f32>;
@group(0) @binding(1) var<storage, read> albedo: array<f32>;
@group(0) @binding(2) var<storage, read> object_order: array<u32>;
@group(0) @binding(3) var<storage, read> thresholds: array<f32>;   // 257: thresholds[k] → code k
@group(0) @binding(4) var<storage, read_write> bytes: array<u32>;
@group(0) @binding(5) var<uniform> params: Params;

fn encode(v: f32) -> u32 {
    if !(v > -3.0e38 && v < 3.0e38) {
        return 0u;   // non-finite: black, as on the CPU
    }
    var lo = 0u;
    var hi = 255u;
    while lo < hi {
        let mid = (lo + hi + 1u) / 2u;
        if v >= thresholds[mid] {
            lo = mid;
        } else {
            hi = mid - 1u;
        }
    }
    return lo;
}

@compute @workgroup_size(64)
fn object(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let w = gid.x + gid.y * 64u * groups.x;
    let n = 3u * params.object;
    if 4u * w >= n {
        return;
    }
    var word = 0u;
    for (var b = 0u; b < 4u; b++) {
        let v = 4u * w + b;
        if v < n {
            let k = object_order[v / 3u];
            let i = 3u * k + v % 3u;
            word |= encode(albedo[i] * sums[i]) << (8u * b);
        }
    }
    bytes[w] = word;
}
