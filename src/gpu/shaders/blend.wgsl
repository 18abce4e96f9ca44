// The blend of one chunk of tiles of one plane set: for each pixel j of the chunk,
//   sums[out_base + j] = Σ_kept r_i · plane_i(j)  (+ addend[out_base + j] when `update.addend`)
// The addend is the light of sources that are not planes of the bundle (the sun's disk, traced
// live), summed on the CPU as `SunFrames::add_all` sums it onto a blend.
// where a plane is zero, constant (`scale`) or dense (`scale · value[offset + k]`, k the pixel's
// index inside its tile). Kept cells in increasing order, as the CPU blend sums them.

struct Entry {
    kind: u32,      // 0 zero, 1 constant, 2 dense
    offset: u32,    // dense: first value, relative to this chunk's values
    scale: f32,
    pad: u32,
}

struct Kept {
    w: vec3<f32>,
    cell: u32,
}

struct Chunk {
    pixels: u32,    // pixels of the chunk
    cells: u32,     // cells of the bundle (entries per tile)
    out_base: u32,  // the chunk's first pixel in the set
    half: u32,      // 1: values are f16 pairs in u32 words; 0: f32
}

struct Update {
    kept: u32,
    addend: u32,    // 1: add `addend` to the sums
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<storage, read> values: array<u32>;
@group(0) @binding(1) var<storage, read> entries: array<Entry>;
@group(0) @binding(2) var<storage, read> pixel_tile: array<u32>;
@group(0) @binding(3) var<storage, read> tile_start: array<u32>;
@group(0) @binding(4) var<storage, read> kept: array<Kept>;
@group(0) @binding(5) var<storage, read_write> sums: array<f32>;
@group(0) @binding(6) var<uniform> chunk: Chunk;
@group(0) @binding(7) var<uniform> update: Update;
@group(0) @binding(8) var<storage, read> addend: array<f32>;

fn value(i: u32) -> f32 {
    if chunk.half == 1u {
        let pair = unpack2x16float(values[i >> 1u]);
        return select(pair.x, pair.y, (i & 1u) == 1u);
    }
    return bitcast<f32>(values[i]);
}

@compute @workgroup_size(64)
fn blend(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = gid.x + gid.y * 64u * groups.x;
    if j >= chunk.pixels {
        return;
    }
    let t = pixel_tile[j];
    let k = j - tile_start[t];
    var acc = vec3<f32>(0.0);
    for (var n = 0u; n < update.kept; n++) {
        let c = kept[n];
        let e = entries[t * chunk.cells + c.cell];
        if e.kind == 1u {
            acc += c.w * e.scale;
        } else if e.kind == 2u {
            acc += c.w * (value(e.offset + k) * e.scale);
        }
    }
    let o = 3u * (chunk.out_base + j);
    if update.addend == 1u {
        acc += vec3<f32>(addend[o], addend[o + 1u], addend[o + 2u]);
    }
    sums[o] = acc.x;
    sums[o + 1u] = acc.y;
    sums[o + 2u] = acc.z;
}
