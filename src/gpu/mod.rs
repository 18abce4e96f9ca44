//! The GPU path (`wgpu`): the same blend, gain map and per-frame composite as the CPU's, on a
//! graphics adapter.
//!
//! - [`GpuContext`]: the adapter and device. [`Backend::Auto`] never takes a CPU (software)
//!   adapter such as Mesa's lavapipe; [`Backend::Gpu`] takes one when there is nothing else, which
//!   is how CI tests this path without a GPU.
//! - [`GpuLighting`] (per lighting update): the bundle's value sections are uploaded once, split
//!   into chunks of tiles that each fit one storage binding (`max_storage_buffer_binding_size`:
//!   128 MiB on lavapipe); per update the kept cells and weights are written, the blend and the
//!   gain levels dispatched, and the [`GainMap`](crate::composite::GainMap) read back.
//! - [`GpuFrames`] (per camera frame): the frame uploaded, composited with the gain map (uploaded
//!   when it changed) and read back.
//!
//! Both are checked against the CPU path ([`crate::blend::tiled`], [`crate::composite`]) on
//! lavapipe in CI (`tests/gpu.rs`). Non-finite blends are the CPU path's business: WGSL does not
//! promise NaN semantics, and a sanitized probe never produces one.

mod frame;
mod lighting;

pub use frame::GpuFrames;
pub use lighting::GpuLighting;

use serde::{Deserialize, Serialize};

/// Where the blend and the composite run (`[run] backend`, `relight run --backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// On the CPU cores (rayon).
    #[default]
    Cpu,
    /// On a GPU adapter; a CPU (software) adapter when there is no other. An error if there is none.
    Gpu,
    /// On a hardware GPU adapter if there is one, else on the CPU cores; says which it chose.
    Auto,
}

/// Why the GPU path cannot run.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter at all.
    #[error(
        "no GPU adapter found (Vulkan): install a driver (on Debian: apt-get install \
         mesa-vulkan-drivers libvulkan1 for the CPU adapter lavapipe) or use backend = \"cpu\""
    )]
    NoAdapter,
    /// The device could not be opened.
    #[error("opening the GPU device {adapter}: {why}")]
    Device {
        /// The adapter's name.
        adapter: String,
        /// What wgpu said.
        why: String,
    },
    /// A bundle piece larger than one storage binding can hold.
    #[error(
        "{what} is {bytes} bytes, over the adapter's largest storage binding ({limit} bytes): \
         use backend = \"cpu\" for this bundle"
    )]
    TooLarge {
        /// What.
        what: String,
        /// Its size.
        bytes: u64,
        /// The limit.
        limit: u64,
    },
    /// A buffer could not be read back.
    #[error("reading back from the GPU: {0}")]
    Readback(String),
    /// Inputs that do not fit the bundle or plan.
    #[error("{0}")]
    Mismatch(String),
}

/// An adapter and its device and queue (cheap to clone: wgpu's handles are shared).
#[derive(Debug, Clone)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter says of itself.
    pub info: wgpu::AdapterInfo,
    /// The device's limits (the adapter's best).
    pub limits: wgpu::Limits,
}

impl GpuContext {
    /// The adapter `backend` asks for: `Ok(None)` for [`Backend::Cpu`], and for [`Backend::Auto`]
    /// when there is no hardware adapter.
    ///
    /// # Errors
    /// [`GpuError::NoAdapter`] for [`Backend::Gpu`] without any adapter; [`GpuError::Device`] when
    /// the chosen one cannot be opened.
    pub fn new(backend: Backend) -> Result<Option<Self>, GpuError> {
        if backend == Backend::Cpu {
            return Ok(None);
        }
        let _span = tracing::info_span!("gpu_context").entered();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN);
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        // Hardware first: discrete, integrated, virtual; then the rest (CPU, other).
        adapters.sort_by_key(|a| match a.get_info().device_type {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            wgpu::DeviceType::Other => 3,
            wgpu::DeviceType::Cpu => 4,
        });
        let adapter = match (backend, adapters.into_iter().next()) {
            (_, None) if backend == Backend::Auto => return Ok(None),
            (_, None) => return Err(GpuError::NoAdapter),
            (Backend::Auto, Some(a)) if a.get_info().device_type == wgpu::DeviceType::Cpu => {
                return Ok(None);
            }
            (_, Some(a)) => a,
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("relight"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: info.name.clone(),
            why: e.to_string(),
        })?;
        Ok(Some(Self {
            device,
            queue,
            info,
            limits,
        }))
    }

    /// One line naming the adapter, for the start of a run.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?} backend, driver {} {})",
            self.info.name,
            self.info.device_type,
            self.info.backend,
            self.info.driver,
            self.info.driver_info
        )
    }

    /// The largest buffer one storage binding may hold.
    pub fn max_binding(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// A storage buffer holding `data`.
    pub(crate) fn storage(&self, label: &str, data: &[u8]) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        // A binding must not be empty.
        let data: &[u8] = if data.is_empty() { &[0; 4] } else { data };
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: data,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// An empty buffer of `bytes` (at least 4) with `usage`.
    pub(crate) fn buffer(
        &self,
        label: &str,
        bytes: u64,
        usage: wgpu::BufferUsages,
    ) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(4).next_multiple_of(4),
            usage,
            mapped_at_creation: false,
        })
    }

    /// A compute pipeline of `entry` in the WGSL `source`, its bind group layout inferred.
    pub(crate) fn pipeline(&self, label: &str, source: &str, entry: &str) -> wgpu::ComputePipeline {
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        self.device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
    }

    /// A bind group of `pipeline`'s group 0 with `buffers` at bindings 0, 1, ….
    pub(crate) fn bind(
        &self,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[&wgpu::Buffer],
    ) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry<'_>> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// Copy `src` into a mappable buffer, wait, and return its bytes (`bytes` of them).
    pub(crate) fn read_back(
        &self,
        encoder: wgpu::CommandEncoder,
        reads: &[(&wgpu::Buffer, &wgpu::Buffer, u64)],
    ) -> Result<Vec<Vec<u8>>, GpuError> {
        let mut encoder = encoder;
        for (src, dst, bytes) in reads {
            encoder.copy_buffer_to_buffer(src, 0, dst, 0, bytes.next_multiple_of(4));
        }
        self.queue.submit([encoder.finish()]);
        let mut out = Vec::with_capacity(reads.len());
        for (_, dst, bytes) in reads {
            let slice = dst.slice(..bytes.next_multiple_of(4));
            let (tx, rx) = std::sync::mpsc::channel();
            slice.map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
            self.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            rx.recv()
                .map_err(|e| GpuError::Readback(e.to_string()))?
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            out.push(view[..*bytes as usize].to_vec());
            drop(view);
            dst.unmap();
        }
        Ok(out)
    }
}

/// Write `data` at the start of `buffer` without copying it: its whole 4-byte words as they are,
/// then its last 1–3 bytes padded with zeros (a queue write is a multiple of 4 bytes).
pub(crate) fn write_padded(queue: &wgpu::Queue, buffer: &wgpu::Buffer, data: &[u8]) {
    let whole = data.len() / 4 * 4;
    if whole > 0 {
        queue.write_buffer(buffer, 0, &data[..whole]);
    }
    if whole < data.len() {
        let mut tail = [0u8; 4];
        tail[..data.len() - whole].copy_from_slice(&data[whole..]);
        queue.write_buffer(buffer, whole as u64, &tail);
    }
}

/// Workgroups of 64 for `n` invocations, as a 2D grid under the 65535-per-dimension limit; the
/// shaders index `gid.x + gid.y · 64 · groups.x`.
pub(crate) fn groups(n: u32) -> (u32, u32) {
    let g = n.div_ceil(64).max(1);
    let x = g.min(65535);
    (x, g.div_ceil(x))
}
