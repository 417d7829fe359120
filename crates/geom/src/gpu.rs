//! The GPU runtime: one wgpu device for the process, and compute kernels over grids.
//!
//! [`Gpu::get`] takes a hardware adapter first, else a software one (lavapipe), else gives
//! `None`, and the callers fall back to the CPU twin of each kernel. WGSL sources live in
//! `shaders/` and are compiled into the binary.

use std::sync::OnceLock;
use wgpu::util::DeviceExt;

/// Every WGSL file of the workspace, by name (for validation and for kernels).
pub const SHADERS: &[(&str, &str)] = &[
    (
        "schwarz_p.wgsl",
        include_str!("../../../shaders/schwarz_p.wgsl"),
    ),
    ("foam.wgsl", include_str!("../../../shaders/foam.wgsl")),
    (
        "foam_tiles.wgsl",
        include_str!("../../../shaders/foam_tiles.wgsl"),
    ),
];

/// A wgpu device and queue.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
}

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter (hardware or software Vulkan) is available: {0}")]
    NoAdapter(String),
    #[error("the GPU device could not be created: {0}")]
    Device(String),
    #[error("reading back GPU results failed: {0}")]
    Readback(String),
}

static GPU: OnceLock<Result<Gpu, String>> = OnceLock::new();

impl Gpu {
    /// The process-wide device, created on first use. `WGPU_BACKEND` and
    /// `WGPU_ADAPTER_NAME` are honoured.
    pub fn get() -> Result<&'static Gpu, GpuError> {
        GPU.get_or_init(|| pollster::block_on(Gpu::create()).map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| GpuError::NoAdapter(e.clone()))
    }

    /// A device if there is one; otherwise says on stderr that the CPU is used.
    pub fn get_or_warn() -> Option<&'static Gpu> {
        match Gpu::get() {
            Ok(g) => Some(g),
            Err(e) => {
                static WARNED: OnceLock<()> = OnceLock::new();
                WARNED.get_or_init(|| eprintln!("note: {e}; computing on the CPU instead"));
                None
            }
        }
    }

    async fn create() -> Result<Gpu, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env());
        let mut adapter = None;
        let mut why = String::new();
        for fallback in [false, true] {
            let opts = wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: fallback,
                compatible_surface: None,
                ..Default::default()
            };
            match instance.request_adapter(&opts).await {
                Ok(a) => {
                    adapter = Some(a);
                    break;
                }
                Err(e) => why = e.to_string(),
            }
        }
        let adapter = adapter.ok_or(GpuError::NoAdapter(why))?;
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("trabecula"),
                required_features: wgpu::Features::empty(),
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Gpu {
            device,
            queue,
            info: adapter.get_info(),
            limits,
        })
    }

    /// True for CPU implementations (lavapipe/llvmpipe, WARP, SwiftShader).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Largest number of f32 one storage buffer may hold on this device.
    pub fn max_f32_per_buffer(&self) -> usize {
        (self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
            / 4) as usize
    }
}

/// A compute pipeline with the layout every Trabecula kernel uses: binding 0 a uniform
/// parameter block, 1 a read-only storage input, 2 the read-write f32 output.
pub struct Kernel {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl Kernel {
    pub fn new(gpu: &Gpu, wgsl: &str, entry: &str) -> Kernel {
        let module = gpu
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(entry),
                source: wgpu::ShaderSource::Wgsl(wgsl.into()),
            });
        let pipeline = gpu
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            });
        let layout = pipeline.get_bind_group_layout(0);
        Kernel { pipeline, layout }
    }

    /// Runs the kernel over `workgroups` and reads back `out_len` f32.
    pub fn run(
        &self,
        gpu: &Gpu,
        params: &[u8],
        input: &[u8],
        out_len: usize,
        workgroups: [u32; 3],
    ) -> Result<Vec<f32>, GpuError> {
        let d = &gpu.device;
        let uniform = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: params,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        // Storage buffers may not be empty.
        let input = if input.is_empty() {
            &[0u8; 4][..]
        } else {
            input
        };
        let input = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("input"),
            contents: input,
            usage: wgpu::BufferUsages::STORAGE,
        });
        let size = (out_len.max(1) * 4) as u64;
        let output = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("output"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: input.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: output.as_entire_binding(),
                },
            ],
        });
        let mut enc = d.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
        }
        enc.copy_buffer_to_buffer(&output, 0, &readback, 0, size);
        gpu.queue.submit([enc.finish()]);
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        d.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let view = slice
            .get_mapped_range()
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let mut out: Vec<f32> = bytemuck::cast_slice(&view).to_vec();
        drop(view);
        readback.unmap();
        out.truncate(out_len);
        Ok(out)
    }
}

/// Splits a 1-D count of `wg`-wide workgroups into a 2-D dispatch under the 65535 limit.
pub fn dispatch_1d(count: usize, wg: usize) -> [u32; 3] {
    let groups = count.div_ceil(wg).max(1);
    let x = groups.min(65535);
    [x as u32, groups.div_ceil(x) as u32, 1]
}
