//! The one GPU context: adapter choice, device and queue, the lazy pipeline cache, dispatch and readback.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex};

use bytemuck::Pod;

use crate::error::{Error, Result};
use crate::kernels::{Access, Kernel, Shader};

/// Which adapter to open. `from_env` reads `MANIFOLD_BACKEND` and `MANIFOLD_ADAPTER`.
#[derive(Clone, Debug, Default)]
pub struct Selection {
    /// Restrict to one backend; `None` means Vulkan, Metal and DX12.
    pub backend: Option<wgpu::Backends>,
    /// Pick the first adapter whose name contains this, case-insensitively.
    pub adapter: Option<String>,
}

impl Selection {
    pub fn from_env() -> Result<Self> {
        let backend = match std::env::var("MANIFOLD_BACKEND") {
            Ok(name) if !name.is_empty() => Some(match name.to_ascii_lowercase().as_str() {
                "vulkan" => wgpu::Backends::VULKAN,
                "metal" => wgpu::Backends::METAL,
                "dx12" => wgpu::Backends::DX12,
                _ => return Err(Error::UnknownBackend(name)),
            }),
            _ => None,
        };
        let adapter = std::env::var("MANIFOLD_ADAPTER").ok().filter(|name| !name.is_empty());
        Ok(Selection { backend, adapter })
    }
}

/// A buffer range bound to one kernel binding.
#[derive(Clone, Copy)]
pub struct View<'a> {
    pub buffer: &'a wgpu::Buffer,
    /// Byte offset; a multiple of the device's storage-offset alignment.
    pub offset: u64,
    /// Byte size.
    pub size: u64,
}

struct Pipeline {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

/// One recorded kernel launch: pipeline, bindings, its own params uniform and the grid.
/// Built once, recorded into as many steps as needed; `set_params` updates the uniform.
pub struct Dispatch {
    kernel: Kernel,
    pipeline: Arc<Pipeline>,
    bind_group: wgpu::BindGroup,
    uniform: wgpu::Buffer,
    groups: [u32; 3],
}

impl Dispatch {
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Queues a params update; it lands before the next submit.
    pub fn set_params<P: Pod>(&self, gpu: &Gpu, params: &P) {
        gpu.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(params));
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(&self.pipeline.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.dispatch_workgroups(self.groups[0], self.groups[1], self.groups[2]);
    }
}

/// Keeps a headless machine's Vulkan start-up quiet. Mesa's device-select layer asks Wayland for the
/// default GPU, and without a usable `XDG_RUNTIME_DIR` libwayland prints "error: XDG_RUNTIME_DIR is
/// invalid or not set in the environment." for every instance, which reads as a failure though
/// nothing failed. With no such directory there is no Wayland session to ask, so this sets
/// `NODEVICE_SELECT=1`, which turns the layer off; the layer only reorders devices, and
/// [`Gpu::with_selection`] ranks them itself. A `NODEVICE_SELECT` the user set is kept.
///
/// # Safety
/// It changes the process environment: call it first thing in `main`, before any thread exists.
pub unsafe fn quiet_headless_vulkan() {
    let runtime_dir = std::env::var_os("XDG_RUNTIME_DIR");
    let usable = runtime_dir.is_some_and(|dir| std::path::Path::new(&dir).is_absolute());
    if !usable && std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: the caller runs this before any other thread exists.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

/// Device, queue, adapter facts and the pipeline cache. Cheap to share behind a reference.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    /// Subgroup operations over subgroups of at least 8 invocations (conv1d's lanes kernels).
    subgroups: bool,
    modules: Mutex<HashMap<Shader, wgpu::ShaderModule>>,
    pipelines: Mutex<HashMap<Kernel, Arc<Pipeline>>>,
    uncaptured: Arc<Mutex<Vec<String>>>,
}

fn device_rank(kind: wgpu::DeviceType) -> u8 {
    match kind {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

impl Gpu {
    /// Opens the adapter named by the environment (see [`Selection::from_env`]).
    pub fn new() -> Result<Self> {
        Self::with_selection(&Selection::from_env()?)
    }

    /// Opens the best adapter matching `selection`: discrete, then integrated, then CPU (lavapipe).
    pub fn with_selection(selection: &Selection) -> Result<Self> {
        let backends =
            selection.backend.unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12);
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let found: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        if let Some(wanted) = &selection.adapter {
            let wanted = wanted.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&wanted));
        }
        adapters.sort_by_key(|a| device_rank(a.get_info().device_type));
        let Some(adapter) = adapters.into_iter().next() else {
            let mut looked_for = format!("backends {backends:?}");
            if let Some(wanted) = &selection.adapter {
                looked_for += &format!(", name containing `{wanted}`");
            }
            looked_for += &if found.is_empty() {
                ", none present".to_string()
            } else {
                format!(", present: {}", found.join(", "))
            };
            return Err(Error::NoAdapter { looked_for });
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        // conv1d's lanes kernels share a row among the eight invocations of one subgroup.
        let subgroups = adapter.features().contains(wgpu::Features::SUBGROUP) && info.subgroup_min_size >= 8;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("manifold"),
            required_features: if subgroups { wgpu::Features::SUBGROUP } else { wgpu::Features::empty() },
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| Error::RequestDevice { adapter: info.name.clone(), message: e.to_string() })?;
        let uncaptured = Arc::new(Mutex::new(Vec::new()));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |error: wgpu::Error| {
            sink.lock().unwrap_or_else(|p| p.into_inner()).push(error.to_string());
        }));
        Ok(Gpu {
            device,
            queue,
            info,
            limits,
            subgroups,
            modules: Mutex::new(HashMap::new()),
            pipelines: Mutex::new(HashMap::new()),
            uncaptured,
        })
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    /// Whether the device has subgroup operations over at least 8 invocations, which conv1d's
    /// lanes kernels need (`shaders/conv1d_lanes.wgsl`).
    pub fn subgroups(&self) -> bool {
        self.subgroups
    }

    /// Adapter name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub fn adapter_name(&self) -> &str {
        &self.info.name
    }

    /// Driver and version, e.g. `llvmpipe Mesa 22.3.6 (LLVM 15.0.6)`.
    pub fn driver(&self) -> String {
        format!("{} {}", self.info.driver, self.info.driver_info).trim().to_string()
    }

    /// How many pipelines have been compiled so far; each kernel compiles once, on first use.
    pub fn compiled_pipelines(&self) -> usize {
        self.pipelines.lock().unwrap_or_else(|p| p.into_inner()).len()
    }

    /// Largest buffer one binding may cover.
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size)
    }

    /// Alignment of storage-binding offsets, in bytes.
    pub fn storage_alignment(&self) -> u64 {
        u64::from(self.limits.min_storage_buffer_offset_alignment.max(4))
    }

    /// Runs `f` inside validation and out-of-memory error scopes, turning either into a typed error.
    pub fn scoped<T>(&self, context: &str, f: impl FnOnce() -> T) -> Result<T> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let value = f();
        let validation = pollster::block_on(validation.pop());
        let oom = pollster::block_on(oom.pop());
        if oom.is_some() {
            return Err(Error::OutOfMemory { context: context.to_string() });
        }
        if let Some(error) = validation {
            return Err(Error::Validation { context: context.to_string(), message: error.to_string() });
        }
        if let Some(message) = self.uncaptured.lock().unwrap_or_else(|p| p.into_inner()).pop() {
            return Err(Error::Validation { context: context.to_string(), message });
        }
        Ok(value)
    }

    /// A storage buffer of `bytes` bytes, refused if one binding could not cover it.
    pub fn storage_buffer(&self, what: &str, bytes: u64) -> Result<wgpu::Buffer> {
        let limit = self.max_binding_bytes();
        if bytes > limit {
            return Err(Error::TooLarge { what: what.to_string(), bytes, limit });
        }
        self.scoped(what, || {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(what),
                size: bytes.max(4).next_multiple_of(4),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
    }

    fn pipeline(&self, kernel: Kernel) -> Result<Arc<Pipeline>> {
        let mut pipelines = self.pipelines.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(found) = pipelines.get(&kernel) {
            return Ok(found.clone());
        }
        let shader = kernel.shader();
        let mut modules = self.modules.lock().unwrap_or_else(|p| p.into_inner());
        let module = match modules.entry(shader) {
            Entry::Occupied(found) => found.into_mut(),
            Entry::Vacant(slot) => slot.insert(self.scoped(shader.file(), || {
                self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(shader.file()),
                    source: wgpu::ShaderSource::Wgsl(shader.source().into()),
                })
            })?),
        };
        let entries: Vec<wgpu::BindGroupLayoutEntry> = kernel
            .bindings()
            .iter()
            .map(|&(binding, access)| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match access {
                        Access::Uniform => wgpu::BufferBindingType::Uniform,
                        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let context = format!("{}::{}", shader.file(), kernel.entry());
        let pipeline = self.scoped(&context, || {
            let layout = self.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(kernel.entry()),
                entries: &entries,
            });
            let pipeline_layout = self.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(kernel.entry()),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&context),
                layout: Some(&pipeline_layout),
                module,
                entry_point: Some(kernel.entry()),
                compilation_options: Default::default(),
                cache: None,
            });
            Pipeline { pipeline, layout }
        })?;
        let pipeline = Arc::new(pipeline);
        pipelines.insert(kernel, pipeline.clone());
        Ok(pipeline)
    }

    /// Builds a dispatch of `kernel` over `groups` workgroups. `views` are the storage bindings in the
    /// kernel table's order after the params uniform.
    pub fn dispatch<P: Pod>(
        &self,
        kernel: Kernel,
        params: &P,
        views: &[View<'_>],
        groups: [u32; 3],
    ) -> Result<Dispatch> {
        let table = kernel.bindings();
        if table.len() != views.len() + 1 {
            return Err(Error::Shape {
                op: kernel.entry(),
                expected: format!("{} buffers for {kernel:?}", table.len() - 1),
                got: format!("{}", views.len()),
            });
        }
        let limit = self.limits.max_compute_workgroups_per_dimension;
        if let Some(&too_many) = groups.iter().find(|&&g| g > limit) {
            return Err(Error::TooManyWorkgroups { what: format!("{kernel:?}"), groups: u64::from(too_many), limit });
        }
        let pipeline = self.pipeline(kernel)?;
        let bytes = bytemuck::bytes_of(params);
        self.scoped(&format!("binding {kernel:?}"), || {
            let uniform = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: (bytes.len() as u64).next_multiple_of(16),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.queue.write_buffer(&uniform, 0, bytes);
            let mut entries = vec![wgpu::BindGroupEntry { binding: table[0].0, resource: uniform.as_entire_binding() }];
            for (&(binding, _), view) in table[1..].iter().zip(views) {
                entries.push(wgpu::BindGroupEntry {
                    binding,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: view.buffer,
                        offset: view.offset,
                        size: NonZeroU64::new(view.size.max(4)),
                    }),
                });
            }
            let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(kernel.entry()),
                layout: &pipeline.layout,
                entries: &entries,
            });
            Dispatch { kernel, pipeline: pipeline.clone(), bind_group, uniform, groups }
        })
    }

    /// Records `dispatches` in order into one encoder and submits it once. Does not wait.
    pub fn submit<'a>(&self, dispatches: impl IntoIterator<Item = &'a Dispatch>) -> Result<wgpu::SubmissionIndex> {
        self.scoped("submit", || {
            let mut encoder = self.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                for dispatch in dispatches {
                    dispatch.record(&mut pass);
                }
            }
            self.queue.submit([encoder.finish()])
        })
    }

    /// Submits and waits for the GPU to finish.
    pub fn run<'a>(&self, dispatches: impl IntoIterator<Item = &'a Dispatch>) -> Result<()> {
        self.submit(dispatches)?;
        self.wait()
    }

    /// Blocks until all submitted work is done.
    pub fn wait(&self) -> Result<()> {
        self.device.poll(wgpu::PollType::wait_indefinitely()).map(|_| ()).map_err(|e| Error::Readback(e.to_string()))
    }

    /// Copies `view` back to the host as f32s, waiting for the GPU.
    pub fn read(&self, view: View<'_>) -> Result<Vec<f32>> {
        let bytes = self.read_bytes(view)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Copies `view` back to the host, waiting for the GPU.
    pub fn read_bytes(&self, view: View<'_>) -> Result<Vec<u8>> {
        let size = view.size.next_multiple_of(4);
        let staging = self.scoped("readback", || {
            let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut encoder = self.device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(view.buffer, view.offset, &staging, 0, size);
            self.queue.submit([encoder.finish()]);
            staging
        })?;
        let (sender, receiver) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |result| {
            let _ = sender.send(result);
        });
        self.wait()?;
        receiver.recv().map_err(|e| Error::Readback(e.to_string()))?.map_err(|e| Error::Readback(e.to_string()))?;
        let bytes = staging.get_mapped_range(..).map_err(|e| Error::Readback(e.to_string()))?.to_vec();
        staging.unmap();
        Ok(bytes[..view.size as usize].to_vec())
    }

    /// Writes `data` into `view` (queued; lands before the next submit).
    pub fn write(&self, view: View<'_>, data: &[f32]) {
        self.queue.write_buffer(view.buffer, view.offset, bytemuck::cast_slice(data));
    }

    /// Workgroup grid for `n` workgroups, folded into y when x would exceed the device limit.
    pub fn grid(&self, n: u32) -> [u32; 3] {
        let limit = self.limits.max_compute_workgroups_per_dimension.max(1);
        if n <= limit { [n.max(1), 1, 1] } else { [limit, n.div_ceil(limit), 1] }
    }
}
