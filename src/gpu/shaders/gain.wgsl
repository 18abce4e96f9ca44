// The lighting-rate half of the composite (crate::composite, gain docs): per influence pixel in
// raster order the gain level of each channel, two levels per u32 word; per object pixel the
// encoded bytes, four per word. The same rules as the CPU: ratio 1 − D/S, guarded, clamped to
// [0, MAX_GAIN = 4]; the nearest level on the log scale by the mantissa table; identity levels as GAIN_ONE;
// the exact encoder by its thresholds.

struct Params {
    influence: u32,     // influence pixels
    object: u32,        // object pixels
    gain_one: u32,
    top_level: u32,
    levels_per_octave: u32,
    colour: u32,        // 1: the measured shadow colour (gamma below)
    pad0: u32,
    pad1: u32,
    gamma: vec4<f32>,
}

@group(0) @binding(0) var<storage, read> shadow: array<f32>;
@group(0) @binding(1) var<storage, read> unshadowed: array<f32>;
@group(0) @binding(2) var<storage, read> influence_order: array<u32>;
@group(0) @binding(3) var<storage, read> level_below: array<u32>;     // per mantissa bucket
@group(0) @binding(4) var<storage, read> level_boundary: array<u32>;  // per mantissa bucket
@group(0) @binding(5) var<storage, read> identity: array<u32>;        // per level
@group(0) @binding(6) var<storage, read_write> gains: array<u32>;
@group(0) @binding(7) var<uniform> params: Params;

const MIN_UNSHADOWED: f32 = 1e-30;
const BIG: f32 = 3.0e38;

fn ratio(d: f32, s: f32) -> f32 {
    // Every comparison is false for a NaN: such a pixel keeps ratio 1, as on the CPU.
    if !(s > MIN_UNSHADOWED && s < BIG && abs(d) < BIG) {
        return 1.0;
    }
    return clamp(1.0 - d / s, 0.0, 4.0);
}

fn level(g: f32) -> u32 {
    if !(g >= 1.1754944e-38) {
        return select(params.gain_one, 0u, g <= 0.0);
    }
    let bits = bitcast<u32>(min(g, 4.0));
    let octave = i32(bits >> 23u) - 127;
    let m = bits & 0x7fffffu;
    let bucket = m >> 11u;
    let within = i32(level_below[bucket]) + select(0, 1, m >= level_boundary[bucket]);
    let l = i32(params.gain_one) + octave * i32(params.levels_per_octave) + within;
    let c = u32(clamp(l, 0, i32(params.top_level)));
    return select(c, params.gain_one, identity[c] == 1u);
}

fn lum(v: vec3<f32>) -> f32 {
    return 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;
}

fn channel_level(m: u32, c: u32) -> u32 {
    let k = influence_order[m];
    if params.colour == 1u {
        let d = vec3<f32>(shadow[3u * k], shadow[3u * k + 1u], shadow[3u * k + 2u]);
        let s = vec3<f32>(unshadowed[3u * k], unshadowed[3u * k + 1u], unshadowed[3u * k + 2u]);
        let q = ratio(lum(d), lum(s));
        return level(pow(q, params.gamma[c]));
    }
    return level(ratio(shadow[3u * k + c], unshadowed[3u * k + c]));
}

@compute @workgroup_size(64)
fn gain(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let w = gid.x + gid.y * 64u * groups.x;
    let n = 3u * params.influence;
    if 2u * w >= n {
        return;
    }
    var word = 0u;
    for (var h = 0u; h < 2u; h++) {
        let v = 2u * w + h;
        if v < n {
            word |= channel_level(v / 3u, v % 3u) << (16u * h);
        }
    }
    gains[w] = word;
}
