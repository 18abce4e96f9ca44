//! The lighting-rate half on the GPU: the bundle uploaded once, per update the blend of the kept
//! cells and the gain map, read back as a [`GainMap`].

use super::{GpuContext, GpuError, groups};
use crate::blend::BlendSums;
use crate::bundle::{Bundle, PlaneRef, PlaneSet, Precision};
use crate::composite::{
    ApplyTable, CompositePlan, GAIN_ONE, GainMap, LEVELS_PER_OCTAVE, TOP_LEVEL,
};
use glam::Vec3;
use wgpu::BufferUsages as U;

/// Tiles of one set whose dense values fit one storage binding, uploaded with their tables.
#[derive(Debug)]
struct Chunk {
    bind: wgpu::BindGroup,
    pixels: u32,
}

/// The sums of one plane set on the GPU, and the chunks that blend into them.
#[derive(Debug)]
struct SetOnGpu {
    sums: wgpu::Buffer,
    /// Light added to every blend of the set when an update brings it (the sun's disk).
    addend: wgpu::Buffer,
    pixels: u32,
    chunks: Vec<Chunk>,
}

/// The bundle on the GPU, and what one lighting update dispatches.
#[derive(Debug)]
pub struct GpuLighting {
    ctx: GpuContext,
    cells: usize,
    /// Planes per source (3: RGB transport, whose weights are expanded per plane).
    channels: usize,
    blend: wgpu::ComputePipeline,
    sets: [SetOnGpu; 3],
    kept: wgpu::Buffer,
    update: wgpu::Buffer,
    gain: wgpu::ComputePipeline,
    gain_bind: wgpu::BindGroup,
    gain_params: wgpu::Buffer,
    gains: wgpu::Buffer,
    gains_read: wgpu::Buffer,
    object: wgpu::ComputePipeline,
    object_bind: wgpu::BindGroup,
    object_bytes: wgpu::Buffer,
    object_read: wgpu::Buffer,
    influence: u32,
    object_pixels: u32,
    /// Bytes of the bundle on the GPU.
    pub uploaded_bytes: u64,
    /// Chunks (storage bindings) the value sections were split into.
    pub chunks: usize,
    /// One update at a time: the kept list and the parameters are shared buffers.
    busy: std::sync::Mutex<()>,
}

fn words<T: bytemuck::NoUninit>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// What uploading a bundle's plane sets shares: the blend's pipeline and the buffers every chunk
/// binds, and how the values are stored.
struct Upload<'a> {
    ctx: &'a GpuContext,
    bundle: &'a Bundle,
    blend: wgpu::ComputePipeline,
    kept: wgpu::Buffer,
    update: wgpu::Buffer,
    /// Planes per tile.
    cells: usize,
    half: bool,
    /// Bytes a value.
    vbytes: u64,
    /// Bytes of values a chunk may bind.
    limit: u64,
}

impl Upload<'_> {
    /// `set`'s sums and its values in chunks of whole tiles that each fit one binding; the bytes
    /// uploaded are added to `uploaded`.
    fn set(&self, set: PlaneSet, uploaded: &mut u64) -> Result<SetOnGpu, GpuError> {
        let (ctx, bundle, cells) = (self.ctx, self.bundle, self.cells);
        let layout = bundle.set_layout(set);
        let sums = ctx.buffer(
            "sums",
            12 * layout.len() as u64,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        );
        let addend = ctx.buffer("addend", 12 * layout.len() as u64, U::STORAGE | U::COPY_DST);
        // Dense value range of each tile.
        let range = |t: usize| -> Option<(usize, usize)> {
            let len = layout.tiles[t].len();
            let mut r: Option<(usize, usize)> = None;
            for c in 0..cells {
                if let PlaneRef::Dense { offset, .. } = bundle.plane_ref(set, t, c) {
                    let (lo, hi) = r.unwrap_or((offset, offset + len));
                    r = Some((lo.min(offset), hi.max(offset + len)));
                }
            }
            r
        };
        let ranges: Vec<Option<(usize, usize)>> = (0..layout.tiles.len()).map(range).collect();
        let mut chunks = Vec::new();
        let mut t0 = 0;
        while t0 < layout.tiles.len() {
            // Grow the chunk while its values fit one binding.
            let (mut lo, mut hi) = (usize::MAX, 0usize);
            let mut t1 = t0;
            while t1 < layout.tiles.len() {
                if let Some((a, b)) = ranges[t1] {
                    // f16 pairs: start on a whole word.
                    let (l, h) = (lo.min(a) & !1, hi.max(b));
                    if (h - l) as u64 * self.vbytes > self.limit {
                        break;
                    }
                    (lo, hi) = (l, h);
                }
                t1 += 1;
            }
            if t1 == t0 {
                let (a, b) = ranges[t0].unwrap_or((0, 0));
                return Err(GpuError::TooLarge {
                    what: format!("tile {t0} of the {set:?} planes"),
                    bytes: (b - a) as u64 * self.vbytes,
                    limit: self.limit,
                });
            }
            if lo == usize::MAX {
                (lo, hi) = (0, 0);
            }
            chunks.push(self.chunk(set, t0..t1, (lo, hi), (&sums, &addend), uploaded));
            t0 = t1;
        }
        Ok(SetOnGpu {
            sums,
            addend,
            pixels: layout.len() as u32,
            chunks,
        })
    }

    /// Tiles `tiles` of `set`, their dense values `lo..hi`, uploaded with their plane tables and
    /// bound to the blend with the set's `sums` and `addend`.
    fn chunk(
        &self,
        set: PlaneSet,
        tiles: std::ops::Range<usize>,
        (lo, hi): (usize, usize),
        (sums, addend): (&wgpu::Buffer, &wgpu::Buffer),
        uploaded: &mut u64,
    ) -> Chunk {
        let (ctx, bundle, cells) = (self.ctx, self.bundle, self.cells);
        let layout = bundle.set_layout(set);
        let values = bundle.values(set);
        let (t0, t1) = (tiles.start, tiles.end);
        let start_px = layout.tiles[t0].start;
        let end_px = layout.tiles[t1 - 1].end;
        let mut entries: Vec<u32> = Vec::with_capacity(4 * (t1 - t0) * cells);
        let mut pixel_tile: Vec<u32> = Vec::with_capacity(end_px - start_px);
        let mut tile_start: Vec<u32> = Vec::with_capacity(t1 - t0);
        for t in t0..t1 {
            let tile = &layout.tiles[t];
            tile_start.push((tile.start - start_px) as u32);
            pixel_tile.extend(std::iter::repeat_n((t - t0) as u32, tile.len()));
            for c in 0..cells {
                let (kind, offset, scale) = match bundle.plane_ref(set, t, c) {
                    PlaneRef::Zero => (0, 0, 0.0),
                    PlaneRef::Constant(v) => (1, 0, v),
                    PlaneRef::Dense { offset, scale } => (2, (offset - lo) as u32, scale),
                };
                entries.extend([kind, offset, scale.to_bits(), 0]);
            }
        }
        let vbytes = self.vbytes as usize;
        let bytes = &values[lo * vbytes..(hi * vbytes).min(values.len())];
        // `create_buffer_init` pads a length that is not a whole number of words.
        *uploaded += bytes.len() as u64 + 4 * entries.len() as u64;
        let vbuf = ctx.storage("values", bytes);
        let ebuf = ctx.storage("entries", words(&entries));
        let pbuf = ctx.storage("pixel_tile", words(&pixel_tile));
        let tbuf = ctx.storage("tile_start", words(&tile_start));
        let params: [u32; 4] = [
            (end_px - start_px) as u32,
            cells as u32,
            start_px as u32,
            u32::from(self.half),
        ];
        let cbuf = uniform(ctx, "chunk", words(&params));
        let bind = ctx.bind(
            &self.blend,
            &[
                &vbuf,
                &ebuf,
                &pbuf,
                &tbuf,
                &self.kept,
                sums,
                &cbuf,
                &self.update,
                addend,
            ],
        );
        Chunk {
            bind,
            pixels: (end_px - start_px) as u32,
        }
    }
}

/// A uniform buffer holding `contents`.
fn uniform(ctx: &GpuContext, label: &str, contents: &[u8]) -> wgpu::Buffer {
    use wgpu::util::DeviceExt;
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: U::UNIFORM,
        })
}

/// A compute stage after the blend: its pipeline, bind group, output and read-back buffers, and
/// its parameters.
struct Stage {
    pipeline: wgpu::ComputePipeline,
    bind: wgpu::BindGroup,
    out: wgpu::Buffer,
    read: wgpu::Buffer,
    params: wgpu::Buffer,
}

/// The gain levels of the influence pixels from the shadow and unshadowed sums.
fn gain_stage(ctx: &GpuContext, plan: &CompositePlan, sets: &[SetOnGpu; 3]) -> Stage {
    let influence = plan.influence_order().len() as u32;
    let gain = ctx.pipeline("gain", include_str!("shaders/gain.wgsl"), "gain");
    let (below, boundary) = crate::composite::level_tables();
    let below: Vec<u32> = below.iter().map(|&b| u32::from(b)).collect();
    let identity: Vec<u32> = ApplyTable::get()
        .identities()
        .iter()
        .map(|&i| u32::from(i))
        .collect();
    let gain_params = ctx.buffer("gain params", 48, U::UNIFORM | U::COPY_DST);
    let gain_words = u64::from(3 * influence).div_ceil(2);
    let gains = ctx.buffer("gains", 4 * gain_words, U::STORAGE | U::COPY_SRC);
    let gains_read = ctx.buffer("gains read", 4 * gain_words, U::MAP_READ | U::COPY_DST);
    let order = ctx.storage("influence order", words(plan.influence_order()));
    let below_b = ctx.storage("level below", words(&below));
    let boundary_b = ctx.storage("level boundary", words(boundary));
    let identity_b = ctx.storage("identity", words(&identity));
    let bind = ctx.bind(
        &gain,
        &[
            &sets[2].sums,
            &sets[1].sums,
            &order,
            &below_b,
            &boundary_b,
            &identity_b,
            &gains,
            &gain_params,
        ],
    );
    Stage {
        pipeline: gain,
        bind,
        out: gains,
        read: gains_read,
        params: gain_params,
    }
}

/// The object pixels' bytes from the object sums and the albedo.
fn object_stage(
    ctx: &GpuContext,
    bundle: &Bundle,
    plan: &CompositePlan,
    sets: &[SetOnGpu; 3],
) -> Stage {
    let object_pixels = plan.object_order().len() as u32;
    let object = ctx.pipeline("object", include_str!("shaders/object.wgsl"), "object");
    let albedo: Vec<f32> = (0..bundle.region().object.len())
        .flat_map(|k| bundle.albedo(false, k))
        .collect();
    let thresholds: Vec<f32> = crate::color::Srgb8Encoder::default()
        .thresholds()
        .iter()
        .map(|t| t.clamp(-3.4e38, 3.4e38))
        .collect();
    let object_words = u64::from(3 * object_pixels).div_ceil(4);
    let object_bytes = ctx.buffer("object bytes", 4 * object_words, U::STORAGE | U::COPY_SRC);
    let object_read = ctx.buffer("object read", 4 * object_words, U::MAP_READ | U::COPY_DST);
    let object_params = uniform(ctx, "object params", words(&[object_pixels, 0, 0, 0]));
    let albedo_b = ctx.storage("albedo", words(&albedo));
    let oorder = ctx.storage("object order", words(plan.object_order()));
    let thr = ctx.storage("thresholds", words(&thresholds));
    let bind = ctx.bind(
        &object,
        &[
            &sets[0].sums,
            &albedo_b,
            &oorder,
            &thr,
            &object_bytes,
            &object_params,
        ],
    );
    Stage {
        pipeline: object,
        bind,
        out: object_bytes,
        read: object_read,
        params: object_params,
    }
}

impl GpuLighting {
    /// Upload `bundle` (flat or nested: its sources are what the weights index) for `plan`.
    ///
    /// # Errors
    /// [`GpuError::TooLarge`] when one tile's values alone exceed a storage binding.
    pub fn new(ctx: &GpuContext, bundle: &Bundle, plan: &CompositePlan) -> Result<Self, GpuError> {
        Self::with_binding_limit(ctx, bundle, plan, ctx.max_binding())
    }

    /// [`GpuLighting::new`] with chunks of at most `limit` bytes of values each (at most the
    /// adapter's): how a bundle larger than one binding is split, testable on a small one.
    ///
    /// # Errors
    /// As [`GpuLighting::new`].
    pub fn with_binding_limit(
        ctx: &GpuContext,
        bundle: &Bundle,
        plan: &CompositePlan,
        limit: u64,
    ) -> Result<Self, GpuError> {
        let _span = tracing::info_span!("gpu_upload").entered();
        // Planes per tile; with RGB transport three per source.
        let cells = bundle.planes();
        let half = bundle.header().precision == Precision::F16;
        let up = Upload {
            ctx,
            bundle,
            blend: ctx.pipeline("blend", include_str!("shaders/blend.wgsl"), "blend"),
            kept: ctx.buffer("kept", 16 * cells as u64, U::STORAGE | U::COPY_DST),
            update: ctx.buffer("update", 16, U::UNIFORM | U::COPY_DST),
            cells,
            half,
            vbytes: if half { 2 } else { 4 },
            limit: limit.min(ctx.max_binding()),
        };
        let mut uploaded = 0u64;
        let sets = [
            up.set(PlaneSet::Object, &mut uploaded)?,
            up.set(PlaneSet::Unshadowed, &mut uploaded)?,
            up.set(PlaneSet::Shadow, &mut uploaded)?,
        ];
        let influence = plan.influence_order().len() as u32;
        let object_pixels = plan.object_order().len() as u32;
        let g = gain_stage(ctx, plan, &sets);
        let o = object_stage(ctx, bundle, plan, &sets);
        let chunks = sets.iter().map(|s| s.chunks.len()).sum();
        Ok(Self {
            ctx: ctx.clone(),
            cells,
            channels: bundle.channels(),
            blend: up.blend,
            sets,
            kept: up.kept,
            update: up.update,
            gain: g.pipeline,
            gain_bind: g.bind,
            gain_params: g.params,
            gains: g.out,
            gains_read: g.read,
            object: o.pipeline,
            object_bind: o.bind,
            object_bytes: o.out,
            object_read: o.read,
            influence,
            object_pixels,
            uploaded_bytes: uploaded,
            chunks,
            busy: std::sync::Mutex::new(()),
        })
    }

    /// The context it runs on.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Write the kept cells and weights (and the addend, if any) and encode the blend of every
    /// set.
    fn encode_blend(
        &self,
        r: &[Vec3],
        kept: &[u32],
        addend: Option<&BlendSums>,
    ) -> Result<wgpu::CommandEncoder, GpuError> {
        let sources = self.cells / self.channels;
        if r.len() != sources || kept.iter().any(|&i| i as usize >= sources) {
            return Err(GpuError::Mismatch(format!(
                "{} weights and kept cells up to {:?} for a bundle of {} sources",
                r.len(),
                kept.iter().max(),
                sources
            )));
        }
        if let Some(a) = addend {
            let sets = [&a.object, &a.unshadowed, &a.shadow];
            if let Some((set, got)) = self
                .sets
                .iter()
                .zip(sets)
                .find(|(s, got)| got.len() != s.pixels as usize)
            {
                return Err(GpuError::Mismatch(format!(
                    "an addend of {} pixels for a plane set of {}",
                    got.len(),
                    set.pixels
                )));
            }
            for (set, values) in self.sets.iter().zip(sets) {
                if !values.is_empty() {
                    self.ctx
                        .queue
                        .write_buffer(&set.addend, 0, words(values.as_slice()));
                }
            }
        }
        // RGB transport: a weight per plane, masked to its channel (as `Bundle::plane_weights`).
        let expanded = (self.channels == 3).then(|| crate::bundle::rgb_plane_weights(r, kept));
        let (r, kept) = match &expanded {
            Some((w, k)) => (w.as_slice(), k.as_slice()),
            None => (r, kept),
        };
        let mut sorted = kept.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        let data: Vec<u32> = sorted
            .iter()
            .flat_map(|&i| {
                let w = r[i as usize];
                [w.x.to_bits(), w.y.to_bits(), w.z.to_bits(), i]
            })
            .collect();
        if !data.is_empty() {
            self.ctx.queue.write_buffer(&self.kept, 0, words(&data));
        }
        self.ctx.queue.write_buffer(
            &self.update,
            0,
            words(&[sorted.len() as u32, u32::from(addend.is_some()), 0, 0]),
        );
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("blend"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            pass.set_pipeline(&self.blend);
            for set in &self.sets {
                for c in &set.chunks {
                    let (x, y) = groups(c.pixels);
                    pass.set_bind_group(0, &c.bind, &[]);
                    pass.dispatch_workgroups(x, y, 1);
                }
            }
        }
        Ok(enc)
    }

    /// The blend of the kept cells with weights `r`, plus `addend` if given, read back into `out`
    /// (as [`crate::blend::tiled::blend_into`] and then [`crate::sun::SunFrames::add_all`] give
    /// it; for tests and benches).
    ///
    /// # Errors
    /// [`GpuError`] on mismatched weights or addend, or a failed read-back.
    pub fn blend_sums(
        &self,
        r: &[Vec3],
        kept: &[u32],
        addend: Option<&BlendSums>,
        out: &mut BlendSums,
    ) -> Result<(), GpuError> {
        let _one = self.busy.lock().unwrap_or_else(|e| e.into_inner());
        let enc = self.encode_blend(r, kept, addend)?;
        let reads: Vec<wgpu::Buffer> = self
            .sets
            .iter()
            .map(|s| {
                self.ctx.buffer(
                    "sums read",
                    12 * u64::from(s.pixels),
                    U::MAP_READ | U::COPY_DST,
                )
            })
            .collect();
        let pairs: Vec<(&wgpu::Buffer, &wgpu::Buffer, u64)> = self
            .sets
            .iter()
            .zip(&reads)
            .map(|(s, r)| (&s.sums, r, 12 * u64::from(s.pixels)))
            .collect();
        let bytes = self.ctx.read_back(enc, &pairs)?;
        for (dst, b) in [&mut out.object, &mut out.unshadowed, &mut out.shadow]
            .into_iter()
            .zip(bytes)
        {
            dst.clear();
            dst.extend(
                bytemuck::cast_slice::<u8, f32>(&b)
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]]),
            );
        }
        Ok(())
    }

    /// One lighting update: the blend of the kept cells with weights `r`, plus `addend` (the
    /// light of sources that are not the bundle's: `[run] sun`'s disks, summed onto zero sums by
    /// [`crate::sun::SunFrames::add_all`]) when given, and its gain map (the shadow colour of
    /// [`crate::composite::Compositor::with_shadow_colour`] when `colour` is set), read back into
    /// `map` with its active runs indexed for `plan`.
    ///
    /// # Errors
    /// [`GpuError`] on mismatched weights or addend, or a failed read-back.
    pub fn update(
        &self,
        r: &[Vec3],
        kept: &[u32],
        addend: Option<&BlendSums>,
        colour: Option<[f32; 3]>,
        plan: &CompositePlan,
        map: &mut GainMap,
    ) -> Result<(), GpuError> {
        let _span = tracing::debug_span!("gpu_update", kept = kept.len()).entered();
        let _one = self.busy.lock().unwrap_or_else(|e| e.into_inner());
        let mut enc = self.encode_blend(r, kept, addend)?;
        let g = colour.unwrap_or([1.0; 3]);
        let mut params = [0u32; 12];
        params[..6].copy_from_slice(&[
            self.influence,
            self.object_pixels,
            u32::from(GAIN_ONE),
            u32::from(TOP_LEVEL),
            LEVELS_PER_OCTAVE,
            u32::from(colour.is_some()),
        ]);
        params[8..11].copy_from_slice(&[g[0].to_bits(), g[1].to_bits(), g[2].to_bits()]);
        self.ctx
            .queue
            .write_buffer(&self.gain_params, 0, words(&params));
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            pass.set_pipeline(&self.gain);
            pass.set_bind_group(0, &self.gain_bind, &[]);
            let (x, y) = groups((3 * self.influence).div_ceil(2));
            pass.dispatch_workgroups(x, y, 1);
            pass.set_pipeline(&self.object);
            pass.set_bind_group(0, &self.object_bind, &[]);
            let (x, y) = groups((3 * self.object_pixels).div_ceil(4));
            pass.dispatch_workgroups(x, y, 1);
        }
        let gain_bytes = 4 * u64::from(3 * self.influence).div_ceil(2);
        let object_bytes = 4 * u64::from(3 * self.object_pixels).div_ceil(4);
        let back = self.ctx.read_back(
            enc,
            &[
                (&self.gains, &self.gains_read, gain_bytes),
                (&self.object_bytes, &self.object_read, object_bytes),
            ],
        )?;
        let levels: &[u16] = bytemuck::cast_slice(&back[0]);
        map.gains.clear();
        map.gains
            .extend_from_slice(&levels[..3 * self.influence as usize]);
        map.object.clear();
        map.object
            .extend_from_slice(&back[1][..3 * self.object_pixels as usize]);
        map.index_active(plan);
        Ok(())
    }
}
