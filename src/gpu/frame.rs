//! The camera-rate half on the GPU: per frame the camera bytes uploaded, composited with the gain
//! map (uploaded when it changed) and read back.

use super::{GpuContext, GpuError, groups, write_padded};
use crate::composite::{ApplyTable, CompositePlan, GainMap};
use wgpu::BufferUsages as U;

/// What one camera frame dispatches, for one plan.
#[derive(Debug)]
pub struct GpuFrames {
    ctx: GpuContext,
    pipeline: wgpu::ComputePipeline,
    bind: wgpu::BindGroup,
    camera: wgpu::Buffer,
    gains: wgpu::Buffer,
    object: wgpu::Buffer,
    out: wgpu::Buffer,
    read: wgpu::Buffer,
    size: (u32, u32),
    bytes: usize,
    /// The caller's version of the gain map last uploaded ([`crate::pipeline::Lighting::version`]).
    uploaded: Option<u64>,
    influence: usize,
    object_pixels: usize,
}

impl GpuFrames {
    /// The buffers of `plan`'s frame size.
    pub fn new(ctx: &GpuContext, plan: &CompositePlan) -> Self {
        let (w, h) = plan.size();
        let bytes = 3 * w as usize * h as usize;
        let words = (bytes as u64).div_ceil(4);
        let pipeline = ctx.pipeline("apply", include_str!("shaders/apply.wgsl"), "apply");
        let camera = ctx.buffer("camera", 4 * words, U::STORAGE | U::COPY_DST);
        let slots = ctx.storage("slots", bytemuck::cast_slice(&plan.pixel_slots()));
        let influence = plan.influence_order().len();
        let object_pixels = plan.object_order().len();
        let gains = ctx.buffer(
            "gains",
            4 * (3 * influence as u64).div_ceil(2),
            U::STORAGE | U::COPY_DST,
        );
        let object = ctx.buffer(
            "object",
            4 * (3 * object_pixels as u64).div_ceil(4),
            U::STORAGE | U::COPY_DST,
        );
        let table = ctx.storage("apply table", ApplyTable::get().bytes());
        let out = ctx.buffer("out", 4 * words, U::STORAGE | U::COPY_SRC);
        let read = ctx.buffer("out read", 4 * words, U::MAP_READ | U::COPY_DST);
        let params = {
            use wgpu::util::DeviceExt;
            ctx.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("apply params"),
                    contents: bytemuck::cast_slice(&[bytes as u32, 0, 0, 0]),
                    usage: U::UNIFORM,
                })
        };
        let bind = ctx.bind(
            &pipeline,
            &[&camera, &slots, &gains, &object, &table, &out, &params],
        );
        Self {
            ctx: ctx.clone(),
            pipeline,
            bind,
            camera,
            gains,
            object,
            out,
            read,
            size: (w, h),
            bytes,
            uploaded: None,
            influence,
            object_pixels,
        }
    }

    /// Composite `camera` (RGB8 of the plan's size) with `map` into `out`; `version` names the
    /// map (a new value uploads it, the same one reuses what is on the GPU).
    ///
    /// # Errors
    /// [`GpuError::Mismatch`] for a frame or map of another size, [`GpuError::Readback`].
    pub fn apply(
        &mut self,
        map: &GainMap,
        version: u64,
        camera: &[u8],
        out: &mut Vec<u8>,
    ) -> Result<(), GpuError> {
        let _span = tracing::debug_span!("gpu_apply").entered();
        if camera.len() != self.bytes
            || map.gains.len() != 3 * self.influence
            || map.object.len() != 3 * self.object_pixels
        {
            return Err(GpuError::Mismatch(format!(
                "a frame of {} bytes and a gain map of {} / {} values for a {}x{} plan",
                camera.len(),
                map.gains.len(),
                map.object.len(),
                self.size.0,
                self.size.1
            )));
        }
        let q = &self.ctx.queue;
        if self.uploaded != Some(version) {
            write_padded(q, &self.gains, bytemuck::cast_slice(&map.gains));
            write_padded(q, &self.object, &map.object);
            self.uploaded = Some(version);
        }
        write_padded(q, &self.camera, camera);
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("apply"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind, &[]);
            let (x, y) = groups(self.bytes.div_ceil(4) as u32);
            pass.dispatch_workgroups(x, y, 1);
        }
        let padded = self.bytes.next_multiple_of(4) as u64;
        enc.copy_buffer_to_buffer(&self.out, 0, &self.read, 0, padded);
        q.submit([enc.finish()]);
        let slice = self.read.slice(..padded);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        out.clear();
        {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            out.extend_from_slice(&view[..self.bytes]);
        }
        self.read.unmap();
        Ok(())
    }
}
