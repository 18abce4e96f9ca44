// The camera-rate half: each byte of the frame, four per u32 word. Outside the region the camera's
// byte; on the object the gain map's byte; on an influence pixel T[level][byte].

struct Params {
    bytes: u32,   // 3 · width · height
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<storage, read> camera: array<u32>;
@group(0) @binding(1) var<storage, read> slots: array<u32>;
@group(0) @binding(2) var<storage, read> gains: array<u32>;
@group(0) @binding(3) var<storage, read> object: array<u32>;
@group(0) @binding(4) var<storage, read> table: array<u32>;
@group(0) @binding(5) var<storage, read_write> out: array<u32>;
@group(0) @binding(6) var<uniform> params: Params;

const SLOT_NONE: u32 = 0xffffffffu;
const SLOT_OBJECT: u32 = 0x80000000u;


@compute @workgroup_size(64)
fn apply(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let w = gid.x + gid.y * 64u * groups.x;
    if 4u * w >= params.bytes {
        return;
    }
    let cam = camera[w];
    var word = 0u;
    for (var b = 0u; b < 4u; b++) {
        let i = 4u * w + b;
        var v = (cam >> (8u * b)) & 0xffu;
        if i < params.bytes {
            let slot = slots[i / 3u];
            let c = i % 3u;
            if slot != SLOT_NONE {
                if (slot & SLOT_OBJECT) != 0u {
                    let o = 3u * (slot & 0x7fffffffu) + c;
                    v = (object[o >> 2u] >> (8u * (o & 3u))) & 0xffu;
                } else {
                    let g = 3u * slot + c;
                    let level = (gains[g >> 1u] >> (16u * (g & 1u))) & 0xffffu;
                    let t = (level << 8u) | v;
                    v = (table[t >> 2u] >> (8u * (t & 3u))) & 0xffu;
                }
            }
        }
        word |= v << (8u * b);
    }
    out[w] = word;
}
