//! Adapter choice, device and every pipeline, created once per backend.
use super::shaders::{self, Shader};
use crate::{Error, Result};

/// How a kernel sees each binding after the uniform parameters at binding 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Read,
    Write,
}

/// A pipeline with its explicit bind-group layout (binding 0 = uniform parameters).
pub struct Kernel {
    pub name: &'static str,
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
    /// Threads per workgroup along x and y, so the host can size dispatches.
    pub workgroup: (u32, u32),
}

pub struct Kernels {
    pub gray: Kernel,
    pub bilinear: Kernel,
    pub halve: Kernel,
    pub fast: Kernel,
    pub nms: Kernel,
    pub smooth_h: Kernel,
    pub smooth_v: Kernel,
    pub orient: Kernel,
    pub describe: Kernel,
    pub warp: Kernel,
    pub stats: Kernel,
    pub blend: Kernel,
    pub dense_similarity: Kernel,
    pub dense_gauss_newton: Kernel,
}

pub struct Context {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub kernels: Kernels,
    /// Whether passes carry timestamp writes (Features::TIMESTAMP_QUERY was available).
    pub timestamps: bool,
    /// Nanoseconds per timestamp tick.
    pub timestamp_period: f64,
    pub limits: wgpu::Limits,
    /// Stride between parameter slots in the uniform arena.
    pub uniform_align: u64,
    /// Validation errors that escaped an error scope; the device keeps running.
    pub uncaptured: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

/// Which adapters count for a request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterPolicy {
    /// Any adapter, software rasterisers such as llvmpipe included (`--backend gpu`).
    Any,
    /// Only a hardware GPU (`--backend auto`).
    HardwareOnly,
}

fn type_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn backend_rank(b: wgpu::Backend) -> u32 {
    // Vulkan first: it is the path tested with lavapipe, and GL lacks compute features we use.
    match b {
        wgpu::Backend::Vulkan => 0,
        wgpu::Backend::Metal | wgpu::Backend::Dx12 => 1,
        _ => 2,
    }
}

/// A one-line description of an adapter, as the report and the bench show it.
pub fn describe_adapter(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// The adapter to use, or a message saying why there is none. `IRFUSE_ADAPTER=substring` keeps
/// only adapters whose name contains it (case-insensitive).
pub fn choose_adapter(policy: AdapterPolicy) -> std::result::Result<wgpu::Adapter, String> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let all = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let wanted = std::env::var("IRFUSE_ADAPTER")
        .ok()
        .filter(|s| !s.is_empty())
        .map(|s| s.to_lowercase());
    let seen: Vec<String> = all
        .iter()
        .map(|a| describe_adapter(&a.get_info()))
        .collect();
    let mut ok: Vec<wgpu::Adapter> = all
        .into_iter()
        .filter(|a| {
            let info = a.get_info();
            // Compute shaders are all we need; an adapter without them cannot run a stage.
            let compute = a
                .get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS);
            let name_ok = wanted
                .as_ref()
                .map_or(true, |w| info.name.to_lowercase().contains(w));
            let type_ok = policy == AdapterPolicy::Any || info.device_type != wgpu::DeviceType::Cpu;
            compute && name_ok && type_ok
        })
        .collect();
    ok.sort_by_key(|a| {
        let i = a.get_info();
        (type_rank(i.device_type), backend_rank(i.backend))
    });
    ok.into_iter().next().ok_or_else(|| {
        let found = if seen.is_empty() {
            "no adapters found".to_string()
        } else {
            format!("adapters found: {}", seen.join("; "))
        };
        let filter = wanted
            .map(|w| format!(" matching IRFUSE_ADAPTER='{w}'"))
            .unwrap_or_default();
        let kind = match policy {
            AdapterPolicy::Any => "GPU adapter",
            AdapterPolicy::HardwareOnly => "hardware GPU adapter",
        };
        format!(
            "no usable {kind}{filter} ({found}); install a Vulkan driver, e.g. lavapipe: \
             apt-get install -y mesa-vulkan-drivers libvulkan1"
        )
    })
}

fn kernel(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    name: &'static str,
    entry: &str,
    bindings: &[Access],
    workgroup: (u32, u32),
) -> Kernel {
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
    for (i, a) in bindings.iter().enumerate() {
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: i as u32 + 1,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage {
                    read_only: *a == Access::Read,
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        });
    }
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(name),
        entries: &entries,
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(name),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(name),
        layout: Some(&pl),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    Kernel {
        name,
        pipeline,
        layout,
        workgroup,
    }
}

impl Context {
    pub fn new(adapter: wgpu::Adapter) -> Result<Context> {
        let info = adapter.get_info();
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let required_features = if timestamps {
            wgpu::Features::TIMESTAMP_QUERY
        } else {
            wgpu::Features::empty()
        };
        // The adapter's own limits: large frames need large storage bindings.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("irfuse"),
            required_features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| {
            Error::GpuUnavailable(format!(
                "GPU adapter {}: cannot open a device: {e}",
                describe_adapter(&info)
            ))
        })?;
        let uncaptured = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        {
            let sink = uncaptured.clone();
            device.on_uncaptured_error(std::sync::Arc::new(move |e: wgpu::Error| {
                if let Ok(mut v) = sink.lock() {
                    v.push(e.to_string());
                }
            }));
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = |stage: Shader| {
            let src = shaders::source(stage);
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(stage.name()),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            })
        };
        use Access::{Read as R, Write as W};
        let (gray, resize, fast, nms, smooth, orient, describe) = (
            module(Shader::Gray),
            module(Shader::Resize),
            module(Shader::Fast),
            module(Shader::Nms),
            module(Shader::Smooth),
            module(Shader::Orient),
            module(Shader::Describe),
        );
        let (warp, stats, blend) = (
            module(Shader::Warp),
            module(Shader::Stats),
            module(Shader::Blend),
        );
        let dense = module(Shader::DenseTerms);
        let d = &device;
        let kernels = Kernels {
            gray: kernel(d, &gray, "gray", "main", &[R, W], (256, 1)),
            bilinear: kernel(d, &resize, "resize", "bilinear", &[R, R, W], (256, 1)),
            halve: kernel(d, &resize, "halve", "halve", &[R, R, W], (256, 1)),
            fast: kernel(d, &fast, "fast", "main", &[R, W], (256, 1)),
            nms: kernel(d, &nms, "nms", "main", &[R, W, W], (16, 16)),
            smooth_h: kernel(d, &smooth, "smooth", "horizontal", &[R, W], (256, 1)),
            smooth_v: kernel(d, &smooth, "smooth", "vertical", &[R, W], (256, 1)),
            orient: kernel(d, &orient, "orient", "main", &[R, R, R, W], (32, 1)),
            describe: kernel(d, &describe, "describe", "main", &[R, R, R, R, W], (256, 1)),
            warp: kernel(d, &warp, "warp", "main", &[R, W, W], (256, 1)),
            stats: kernel(d, &stats, "stats", "main", &[R, R, R, R, W], (256, 1)),
            blend: kernel(d, &blend, "blend", "main", &[R, R, R, R, W], (256, 1)),
            dense_similarity: kernel(
                d,
                &dense,
                "dense_terms",
                "similarity",
                &[R, R, R, W],
                (64, 1),
            ),
            dense_gauss_newton: kernel(
                d,
                &dense,
                "dense_terms",
                "gauss_newton",
                &[R, R, R, W],
                (64, 1),
            ),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::GpuFailed(format!(
                "GPU adapter {}: building the pipelines failed: {e}",
                describe_adapter(&info)
            )));
        }
        let timestamp_period = queue.get_timestamp_period() as f64;
        let uniform_align = (limits.min_uniform_buffer_offset_alignment as u64).max(256);
        Ok(Context {
            device,
            queue,
            info,
            kernels,
            timestamps,
            timestamp_period,
            limits,
            uniform_align,
            uncaptured,
        })
    }
}
