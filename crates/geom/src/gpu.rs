//! The GPU runtime: one wgpu device for the process, and compute kernels over grids.
//!
//! [`Gpu::get`] takes a hardware adapter first, else a software one (lavapipe), else gives
//! an error that names every backend tried and what it gave; the callers then fall back to
//! the CPU twin of each kernel. WGSL sources live in the workspace's `shaders/` folder and are
//! compiled into the binary of the crate that owns them (geom lists its own in [`SHADERS`]).
//!
//! Kernels are made for repeated work (optimisation loops evaluate fields every
//! iteration): [`Gpu::kernel`] compiles each pipeline once per device and caches it, and a
//! [`Kernel`] keeps its buffers between calls, growing them only when a call needs more.
//! Parameter blocks are `#[repr(C)]` [`bytemuck::Pod`] structs whose layout is checked
//! against the WGSL `struct` by tests (the hidden `gpu::layout` module and
//! `assert_wgsl_layout!` macro, naga's reflection of the WGSL).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// `shaders/schwarz_p.wgsl`: the Schwarz P field over a grid (`grid`) or at points (`points`).
pub const SCHWARZ_P: &str = include_str!("../../../shaders/schwarz_p.wgsl");

/// geom's WGSL files, by name (for validation and for kernels). Other crates list their own
/// (e.g. `foam::gpu::SHADERS`).
pub const SHADERS: &[(&str, &str)] = &[("schwarz_p.wgsl", SCHWARZ_P)];

/// A wgpu device and queue, with the kernels compiled for it.
pub struct Gpu {
    /// The wgpu device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter it was created on (name, type, backend).
    pub info: wgpu::AdapterInfo,
    /// The limits it was created with: all the adapter offers.
    pub limits: wgpu::Limits,
    kernels: Mutex<HashMap<&'static str, Arc<OnceLock<Arc<Kernel>>>>>,
}

/// Why there is no GPU to use, or why a kernel call failed.
#[derive(Clone, Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter: per backend tried, what it gave (or why `WGPU_ADAPTER_NAME` matched none).
    #[error("no GPU adapter (hardware or software Vulkan) is available: {0}")]
    NoAdapter(String),
    /// The adapter was found but refused the device (the adapter, and wgpu's error).
    #[error("the GPU device could not be created: {0}")]
    Device(String),
    /// Waiting for or mapping a kernel's results failed (wgpu's error).
    #[error("reading back GPU results failed: {0}")]
    Readback(String),
    /// A kernel call the kernel or the device cannot take (wrong number of inputs, a buffer
    /// over the device's limit).
    #[error("GPU kernel call refused: {0}")]
    Call(String),
}

static GPU: OnceLock<Result<Gpu, GpuError>> = OnceLock::new();

impl Gpu {
    /// The process-wide device, created on first use. `WGPU_BACKEND` (which backends to try)
    /// and `WGPU_ADAPTER_NAME` (a substring of the adapter's name) are honoured. Without an
    /// adapter the error says, per backend tried, what it gave (no loader, no driver, no
    /// adapter, the request's error).
    pub fn get() -> Result<&'static Gpu, GpuError> {
        GPU.get_or_init(|| pollster::block_on(Gpu::create()))
            .as_ref()
            .map_err(Clone::clone)
    }

    /// A device if there is one; otherwise says once on stderr why not and that the CPU is
    /// used.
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
        let desc = wgpu::InstanceDescriptor::new_without_display_handle().with_env();
        let requested = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = match std::env::var("WGPU_ADAPTER_NAME") {
            Ok(name) if !name.is_empty() => {
                let want = name.to_lowercase();
                let all = instance.enumerate_adapters(requested).await;
                let names: Vec<String> = all.iter().map(|a| describe(&a.get_info())).collect();
                all.into_iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&want))
                    .ok_or_else(|| {
                        GpuError::NoAdapter(format!(
                            "WGPU_ADAPTER_NAME={name:?} matches none of the adapters found ({})",
                            if names.is_empty() {
                                "none".to_string()
                            } else {
                                names.join(", ")
                            }
                        ))
                    })?
            }
            _ => {
                let mut failures = Vec::new();
                let mut found = None;
                for fallback in [false, true] {
                    let opts = wgpu::RequestAdapterOptions {
                        power_preference: wgpu::PowerPreference::HighPerformance,
                        force_fallback_adapter: fallback,
                        compatible_surface: None,
                        ..Default::default()
                    };
                    match instance.request_adapter(&opts).await {
                        Ok(a) => {
                            found = Some(a);
                            break;
                        }
                        Err(e) => failures.push(e.to_string()),
                    }
                }
                match found {
                    Some(a) => a,
                    None => {
                        let mut why = diagnose(&instance, requested).await;
                        if failures.len() == 2 && failures[0] == failures[1] {
                            why.push(format!(
                                "adapter request failed (hardware, then software): {}",
                                failures[0]
                            ));
                        } else {
                            for (kind, f) in ["hardware", "software"].iter().zip(&failures) {
                                why.push(format!("{kind} adapter request failed: {f}"));
                            }
                        }
                        return Err(GpuError::NoAdapter(why.join("; ")));
                    }
                }
            }
        };
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("trabecula"),
                required_features: wgpu::Features::empty(),
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::Device(format!("{} ({e})", describe(&adapter.get_info()))))?;
        Ok(Gpu {
            device,
            queue,
            info: adapter.get_info(),
            limits,
            kernels: Mutex::new(HashMap::new()),
        })
    }

    /// True for CPU implementations (lavapipe/llvmpipe, WARP, SwiftShader).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Largest number of f32 one storage buffer may hold on this device.
    pub fn max_f32_per_buffer(&self) -> usize {
        (self.max_storage_bytes() / 4) as usize
    }

    fn max_storage_bytes(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// The kernel `entry` of `wgsl` with one input binding (binding 1; the output at 2),
    /// compiled on the first call for `key` and shared afterwards. `key` names the pair
    /// (`wgsl`, `entry`) for the whole process: use one per kernel, e.g. `"geom.schwarz_p.grid"`.
    pub fn kernel(&self, key: &'static str, wgsl: &str, entry: &str) -> Arc<Kernel> {
        self.kernel_with_inputs(key, wgsl, entry, 1)
    }

    /// As [`Self::kernel`], for a kernel with `inputs` read-only storage bindings
    /// (1..=inputs) and the output at `inputs + 1`; the shader need not use every binding.
    pub fn kernel_with_inputs(
        &self,
        key: &'static str,
        wgsl: &str,
        entry: &str,
        inputs: usize,
    ) -> Arc<Kernel> {
        // The map's lock is held only to find the key's slot: compiling one kernel does not
        // hold up the others.
        let slot = self
            .kernels
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry(key)
            .or_default()
            .clone();
        let k = slot
            .get_or_init(|| Arc::new(Kernel::with_inputs(self, wgsl, entry, inputs)))
            .clone();
        debug_assert!(
            k.entry == entry && k.inputs == inputs,
            "kernel key {key:?} reused for another entry point or binding count"
        );
        k
    }
}

/// "name (type, backend)" of an adapter.
fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend)
}

/// Per backend requested: what it gave.
async fn diagnose(instance: &wgpu::Instance, requested: wgpu::Backends) -> Vec<String> {
    let compiled = wgpu::Instance::enabled_backend_features();
    let explicit = std::env::var_os("WGPU_BACKEND").is_some();
    let mut out = Vec::new();
    for backend in wgpu::Backend::ALL {
        let bit = wgpu::Backends::from(backend);
        if backend == wgpu::Backend::Noop || !requested.contains(bit) {
            continue;
        }
        if !compiled.contains(bit) {
            if explicit {
                out.push(format!("{backend:?}: support not compiled in"));
            }
            continue;
        }
        let adapters = instance.enumerate_adapters(bit).await;
        if adapters.is_empty() {
            let hint = match backend {
                wgpu::Backend::Vulkan => vulkan_hint(),
                _ => "no adapter (drivers/libraries could not be loaded or found none)".into(),
            };
            out.push(format!("{backend:?}: {hint}"));
        } else {
            let names: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
            out.push(format!("{backend:?}: found {}", names.join(", ")));
        }
    }
    if out.is_empty() {
        out.push(format!(
            "no backend to try (requested {requested:?}, compiled in {compiled:?}; see WGPU_BACKEND)"
        ));
    }
    out
}

/// Why Vulkan gave no adapter, from the files the loader looks for (Linux layout).
fn vulkan_hint() -> String {
    use std::path::PathBuf;
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    // The loader: libvulkan.so.1 on the library path.
    let mut lib_dirs: Vec<PathBuf> = env("LD_LIBRARY_PATH")
        .map(|v| std::env::split_paths(&v).collect())
        .unwrap_or_default();
    for d in ["/lib", "/lib64", "/usr/lib", "/usr/lib64", "/usr/local/lib"] {
        lib_dirs.push(d.into());
        if let Ok(rd) = std::fs::read_dir(d) {
            lib_dirs.extend(
                rd.flatten()
                    .map(|e| e.path())
                    .filter(|p| p.to_string_lossy().ends_with("-linux-gnu")),
            );
        }
    }
    if cfg!(target_os = "linux") && !lib_dirs.iter().any(|d| d.join("libvulkan.so.1").exists()) {
        return "no Vulkan loader (libvulkan.so.1 not found on LD_LIBRARY_PATH or in the \
                system library folders; install libvulkan1)"
            .into();
    }
    // The drivers: ICD manifests.
    let (icds, searched): (Vec<PathBuf>, String) =
        if let Some(v) = env("VK_DRIVER_FILES").or_else(|| env("VK_ICD_FILENAMES")) {
            let files: Vec<PathBuf> = std::env::split_paths(&v).collect();
            let mut list = Vec::new();
            for f in &files {
                if f.is_dir() {
                    list.extend(json_files(f));
                } else if f.exists() {
                    list.push(f.clone());
                }
            }
            (list, format!("VK_DRIVER_FILES/VK_ICD_FILENAMES={v}"))
        } else {
            let mut dirs: Vec<PathBuf> = Vec::new();
            let home = env("HOME").map(PathBuf::from);
            dirs.extend(
                env("XDG_CONFIG_HOME")
                    .map(PathBuf::from)
                    .or_else(|| home.as_ref().map(|h| h.join(".config"))),
            );
            dirs.extend(
                env("XDG_CONFIG_DIRS")
                    .unwrap_or_else(|| "/etc/xdg".into())
                    .split(':')
                    .map(PathBuf::from),
            );
            dirs.push("/etc".into());
            dirs.extend(
                env("XDG_DATA_HOME")
                    .map(PathBuf::from)
                    .or_else(|| home.as_ref().map(|h| h.join(".local/share"))),
            );
            dirs.extend(
                env("XDG_DATA_DIRS")
                    .unwrap_or_else(|| "/usr/local/share:/usr/share".into())
                    .split(':')
                    .map(PathBuf::from),
            );
            let dirs: Vec<PathBuf> = dirs.into_iter().map(|d| d.join("vulkan/icd.d")).collect();
            let list = dirs.iter().flat_map(|d| json_files(d)).collect();
            let shown: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
            (list, shown.join(", "))
        };
    if icds.is_empty() {
        format!(
            "no Vulkan ICD (the loader is there but no driver manifest was found in {searched}; \
             install a driver, e.g. mesa-vulkan-drivers for lavapipe)"
        )
    } else {
        let names: Vec<String> = icds
            .iter()
            .map(|p| {
                p.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        format!(
            "no adapter: the Vulkan loader has driver manifest(s) {} but none gave a device \
             (VK_LOADER_DEBUG=all tells why)",
            names.join(", ")
        )
    }
}

fn json_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json"))
                .collect()
        })
        .unwrap_or_default()
}

/// A compute pipeline with the layout every Trabecula kernel uses: binding 0 a uniform
/// parameter block, bindings 1..=n the read-only storage inputs, binding n + 1 the
/// read-write f32 output (n = 1 for [`Gpu::kernel`]). Made, and cached, by [`Gpu::kernel`]
/// and [`Gpu::kernel_with_inputs`].
///
/// The kernel keeps its buffers (parameters, inputs, output, readback) between calls and
/// grows one only when a call needs more; each call writes its data with
/// `queue.write_buffer` into them, clears the output's used range, dispatches and reads back.
/// Calls from several threads take turns.
pub struct Kernel {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    entry: String,
    inputs: usize,
    state: Mutex<Buffers>,
}

/// A kernel's buffers, kept between calls, and the bind group over them.
#[derive(Default)]
struct Buffers {
    params: Option<wgpu::Buffer>,
    inputs: Vec<Option<wgpu::Buffer>>,
    output: Option<wgpu::Buffer>,
    readback: Option<wgpu::Buffer>,
    bind: Option<wgpu::BindGroup>,
}

impl Buffers {
    fn empty(inputs: usize) -> Buffers {
        Buffers {
            inputs: vec![None; inputs],
            ..Default::default()
        }
    }
}

/// `bytes` rounded up to `align`, at least `align`.
fn padded(bytes: usize, align: u64) -> u64 {
    (bytes as u64).max(1).next_multiple_of(align)
}

impl Kernel {
    /// The kernel `entry` of `wgsl` with `inputs` read-only storage bindings (1..=inputs) and
    /// the output at `inputs + 1`. The shader need not use every binding.
    fn with_inputs(gpu: &Gpu, wgsl: &str, entry: &str, inputs: usize) -> Kernel {
        let d = &gpu.device;
        let module = d.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(entry),
            source: wgpu::ShaderSource::Wgsl(wgsl.into()),
        });
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }];
        entries.extend((1..=inputs as u32).map(|b| storage(b, true)));
        entries.push(storage(inputs as u32 + 1, false));
        let layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(entry),
            entries: &entries,
        });
        let pipeline_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(entry),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        Kernel {
            pipeline,
            layout,
            entry: entry.to_string(),
            inputs,
            state: Mutex::new(Buffers::empty(inputs)),
        }
    }

    /// The number of input bindings.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Frees the buffers kept between calls (the next call allocates them again).
    pub fn release_buffers(&self) {
        *self.state.lock().unwrap_or_else(|e| e.into_inner()) = Buffers::empty(self.inputs);
    }

    /// Runs the kernel over `workgroups` with one input and reads back `out_len` f32
    /// (raw parameter bytes; see [`Self::run_with`] for typed parameters and several inputs).
    pub fn run(
        &self,
        gpu: &Gpu,
        params: &[u8],
        input: &[u8],
        out_len: usize,
        workgroups: [u32; 3],
    ) -> Result<Vec<f32>, GpuError> {
        self.run_raw(gpu, params, &[input], out_len, workgroups)
    }

    /// Runs the kernel with the parameter block `params` (the WGSL `struct` at binding 0),
    /// one byte slice per input binding, over `workgroups`, and reads back `out_len` f32.
    pub fn run_with<P: bytemuck::Pod>(
        &self,
        gpu: &Gpu,
        params: &P,
        inputs: &[&[u8]],
        out_len: usize,
        workgroups: [u32; 3],
    ) -> Result<Vec<f32>, GpuError> {
        self.run_raw(gpu, bytemuck::bytes_of(params), inputs, out_len, workgroups)
    }

    /// The sizes in bytes of the buffers kept (parameters, inputs…, output, readback; 0 for
    /// none yet): for tests of the growth policy.
    #[doc(hidden)]
    pub fn buffer_sizes(&self) -> Vec<u64> {
        let s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let size = |b: &Option<wgpu::Buffer>| b.as_ref().map_or(0, |b| b.size());
        std::iter::once(size(&s.params))
            .chain(s.inputs.iter().map(size))
            .chain([size(&s.output), size(&s.readback)])
            .collect()
    }

    fn run_raw(
        &self,
        gpu: &Gpu,
        params: &[u8],
        inputs: &[&[u8]],
        out_len: usize,
        workgroups: [u32; 3],
    ) -> Result<Vec<f32>, GpuError> {
        if inputs.len() != self.inputs {
            return Err(GpuError::Call(format!(
                "kernel {:?} takes {} input buffer(s), got {}",
                self.entry,
                self.inputs,
                inputs.len()
            )));
        }
        let max = gpu.max_storage_bytes();
        let out_bytes = padded(out_len * 4, 4);
        for (what, n) in inputs
            .iter()
            .map(|i| ("an input", i.len() as u64))
            .chain([("the output", out_bytes)])
        {
            if n > max {
                return Err(GpuError::Call(format!(
                    "kernel {:?}: {what} needs {n} bytes, more than one buffer holds ({max})",
                    self.entry
                )));
            }
        }
        let mut guard = self.state.lock().unwrap_or_else(|e| {
            // A call that panicked may have left a buffer mapped: start afresh.
            let mut g = e.into_inner();
            *g = Buffers::empty(self.inputs);
            g
        });
        let r = self.call(
            gpu, &mut guard, params, inputs, out_len, out_bytes, workgroups,
        );
        if r.is_err() {
            // Same: the readback buffer's state is unknown after a failure.
            *guard = Buffers::empty(self.inputs);
        }
        r
    }

    #[allow(clippy::too_many_arguments)]
    fn call(
        &self,
        gpu: &Gpu,
        s: &mut Buffers,
        params: &[u8],
        inputs: &[&[u8]],
        out_len: usize,
        out_bytes: u64,
        workgroups: [u32; 3],
    ) -> Result<Vec<f32>, GpuError> {
        use wgpu::BufferUsages as U;
        let d = &gpu.device;
        let max = gpu.max_storage_bytes();
        let mut rebind = false;
        // Keeps `slot` if it holds `need` bytes, else allocates at least `need` (twice the
        // old size when that fits, so slowly growing calls reallocate rarely).
        let mut ensure = |slot: &mut Option<wgpu::Buffer>, need: u64, usage, label, cap: u64| {
            let old = slot.as_ref().map_or(0, |b| b.size());
            if old < need {
                let size = need.max((2 * old).min(cap));
                *slot = Some(d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage,
                    mapped_at_creation: false,
                }));
                rebind = true;
            }
        };
        let max_uniform = gpu.limits.max_uniform_buffer_binding_size;
        ensure(
            &mut s.params,
            padded(params.len(), 16),
            U::UNIFORM | U::COPY_DST,
            "params",
            max_uniform,
        );
        for (slot, data) in s.inputs.iter_mut().zip(inputs) {
            ensure(
                slot,
                padded(data.len(), 4),
                U::STORAGE | U::COPY_DST,
                "input",
                max,
            );
        }
        ensure(
            &mut s.output,
            out_bytes,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
            "output",
            max,
        );
        ensure(
            &mut s.readback,
            out_bytes,
            U::MAP_READ | U::COPY_DST,
            "readback",
            max,
        );
        let (params_buf, output, readback) = (
            s.params.as_ref().expect("allocated above"),
            s.output.as_ref().expect("allocated above"),
            s.readback.as_ref().expect("allocated above"),
        );
        if rebind || s.bind.is_none() {
            let mut entries = vec![wgpu::BindGroupEntry {
                binding: 0,
                resource: params_buf.as_entire_binding(),
            }];
            for (i, b) in s.inputs.iter().enumerate() {
                entries.push(wgpu::BindGroupEntry {
                    binding: i as u32 + 1,
                    resource: b.as_ref().expect("allocated above").as_entire_binding(),
                });
            }
            entries.push(wgpu::BindGroupEntry {
                binding: self.inputs as u32 + 1,
                resource: output.as_entire_binding(),
            });
            s.bind = Some(d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&self.entry),
                layout: &self.layout,
                entries: &entries,
            }));
        }
        // Uploads: writes must be multiples of 4 bytes.
        let write = |buf: &wgpu::Buffer, data: &[u8]| {
            if data.len().is_multiple_of(4) {
                gpu.queue.write_buffer(buf, 0, data);
            } else {
                let mut v = data.to_vec();
                v.resize(data.len().next_multiple_of(4), 0);
                gpu.queue.write_buffer(buf, 0, &v);
            }
        };
        if !params.is_empty() {
            write(params_buf, params);
        }
        for (b, data) in s.inputs.iter().zip(inputs) {
            if !data.is_empty() {
                write(b.as_ref().expect("allocated above"), data);
            }
        }
        let mut enc = d.create_command_encoder(&Default::default());
        // As a fresh buffer would be: what the kernel does not write reads back as 0.
        enc.clear_buffer(output, 0, Some(out_bytes));
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, s.bind.as_ref(), &[]);
            pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
        }
        enc.copy_buffer_to_buffer(output, 0, readback, 0, out_bytes);
        gpu.queue.submit([enc.finish()]);
        let slice = readback.slice(..out_bytes);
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

/// Layouts of WGSL structs as naga reflects them, to check the Rust parameter structs
/// against (see `assert_wgsl_layout!`). Test support.
#[doc(hidden)]
pub mod layout {
    use wgpu::naga;

    /// One member of a WGSL struct.
    #[derive(Clone, Debug, PartialEq, Eq)]
    pub struct Member {
        pub name: String,
        pub offset: u32,
        /// WGSL spelling for scalars and vectors (`f32`, `vec3<u32>`), naga's debug form
        /// otherwise.
        pub ty: String,
    }

    /// A WGSL struct: its members in order and its size.
    #[derive(Clone, Debug, PartialEq, Eq)]
    pub struct Struct {
        pub members: Vec<Member>,
        pub span: u32,
    }

    impl Struct {
        /// (name, offset) of every member.
        pub fn offsets(&self) -> Vec<(String, u32)> {
            self.members
                .iter()
                .map(|m| (m.name.clone(), m.offset))
                .collect()
        }
    }

    fn scalar(s: naga::Scalar) -> String {
        let k = match s.kind {
            naga::ScalarKind::Float => "f",
            naga::ScalarKind::Sint => "i",
            naga::ScalarKind::Uint => "u",
            naga::ScalarKind::Bool => return "bool".into(),
            other => return format!("{other:?}{}", s.width * 8),
        };
        format!("{k}{}", s.width * 8)
    }

    /// Why a WGSL struct's layout could not be read.
    #[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
    pub enum LayoutError {
        /// The source does not parse (naga's report).
        #[error("the WGSL does not parse: {0}")]
        Parse(String),
        /// No type of that name.
        #[error("no type {0:?} in the WGSL")]
        NoType(String),
        /// A type of that name that is not a struct.
        #[error("{0:?} is not a struct")]
        NotStruct(String),
    }

    /// The struct `name` of the WGSL source `wgsl`.
    pub fn layout_of(wgsl: &str, name: &str) -> Result<Struct, LayoutError> {
        let module = naga::front::wgsl::parse_str(wgsl)
            .map_err(|e| LayoutError::Parse(e.emit_to_string(wgsl)))?;
        let ty = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .ok_or_else(|| LayoutError::NoType(name.into()))?
            .1;
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            return Err(LayoutError::NotStruct(name.into()));
        };
        let members = members
            .iter()
            .map(|m| Member {
                name: m.name.clone().unwrap_or_default(),
                offset: m.offset,
                ty: match &module.types[m.ty].inner {
                    naga::TypeInner::Scalar(s) => scalar(*s),
                    naga::TypeInner::Vector { size, scalar: s } => {
                        format!("vec{}<{}>", *size as u8, scalar(*s))
                    }
                    other => format!("{other:?}"),
                },
            })
            .collect();
        Ok(Struct {
            members,
            span: *span,
        })
    }

    /// The WGSL spelling of a Rust field type.
    pub trait WgslType {
        const NAME: &'static str;
    }
    macro_rules! wgsl_types {
        ($($t:ty => $n:literal),* $(,)?) => { $(impl WgslType for $t { const NAME: &'static str = $n; })* };
    }
    wgsl_types!(
        f32 => "f32", u32 => "u32", i32 => "i32",
        [f32; 2] => "vec2<f32>", [f32; 3] => "vec3<f32>", [f32; 4] => "vec4<f32>",
        [u32; 2] => "vec2<u32>", [u32; 3] => "vec3<u32>", [u32; 4] => "vec4<u32>",
        [i32; 2] => "vec2<i32>", [i32; 3] => "vec3<i32>", [i32; 4] => "vec4<i32>",
    );

    /// The WGSL spelling of the type of the field `field` picks.
    pub fn type_of<S, T: WgslType>(_field: impl Fn(&S) -> &T) -> &'static str {
        T::NAME
    }
}

/// Asserts that a `#[repr(C)]` Rust struct matches a WGSL struct: the same members in the
/// same order, by name, WGSL type and offset, and the same size.
///
/// `assert_wgsl_layout!(geom::gpu::SCHWARZ_P, "Params", SchwarzPParams { inv_period, level, … })`
/// lists every field of the Rust struct.
#[doc(hidden)]
#[macro_export]
macro_rules! assert_wgsl_layout {
    ($wgsl:expr, $name:expr, $ty:ty { $($field:ident),* $(,)? }) => {{
        let wgsl = $crate::gpu::layout::layout_of($wgsl, $name)
            .unwrap_or_else(|e| panic!("WGSL struct {}: {e}", $name));
        let rust: ::std::vec::Vec<$crate::gpu::layout::Member> = ::std::vec![$(
            $crate::gpu::layout::Member {
                name: ::std::string::String::from(stringify!($field)),
                offset: ::core::mem::offset_of!($ty, $field) as u32,
                ty: ::std::string::String::from($crate::gpu::layout::type_of(|s: &$ty| &s.$field)),
            }
        ),*];
        assert_eq!(
            rust,
            wgsl.members,
            "{} (Rust) and {} (WGSL): members differ",
            stringify!($ty),
            $name
        );
        assert_eq!(
            ::core::mem::size_of::<$ty>() as u32,
            wgsl.span,
            "{} (Rust) and {} (WGSL): sizes differ",
            stringify!($ty),
            $name
        );
    }};
}
