//! The GPU backend: every per-pixel stage as a WGSL compute shader on wgpu, bit-exact against the
//! CPU reference in `crate::cpu` for the integer stages (docs/GPU.md gives the design: buffers,
//! exactness strategy per kernel, the compaction overflow rule, timing).
//!
//! The device, pipelines and bind-group layouts are created once in [`GpuBackend::new`]; work
//! buffers come from a pool keyed by size and are reused across frames. A `features` call is two
//! submissions (detection, then orientation + description), reading back only the compacted
//! candidates, the orientation bins and the descriptors.

pub mod batch;
pub mod compose;
pub mod context;
pub mod features;
pub mod params;
pub mod plan;
pub mod pool;
pub mod shaders;
pub mod stages;

use crate::backend::{Backend, BackendKind, Composite};
use crate::compose::OverlayStats;
use crate::cpu::blend::BlendParams;
use crate::features::{DetectorOptions, Features};
use crate::image::{Gray8, Rgb8};
use crate::{Error, Result};
use batch::Resources;
use context::{AdapterPolicy, Context};
use std::sync::Mutex;

pub use context::describe_adapter;

/// Usage of every work buffer, so that all of them share one pool class per size.
pub(crate) const WORK: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

/// Host-built tables uploaded once: orientation disk and bin directions, descriptor pattern.
pub(crate) struct Statics {
    pub orient_tables: wgpu::Buffer,
    pub pattern: wgpu::Buffer,
    /// Bound where a kernel's layout has a slot the entry point does not read.
    pub dummy: wgpu::Buffer,
}

/// Mutable per-device state behind the backend's lock.
pub struct Gpu {
    pub ctx: Context,
    pub res: Resources,
    pub(crate) statics: Statics,
    /// GPU milliseconds per stage since the last [`Gpu::take_timings`].
    timings: Vec<(String, f64)>,
    /// Candidate-buffer capacity per level before the overflow rule; None = the default rule.
    pub initial_capacity: Option<usize>,
    /// How many levels needed the overflow re-run (tests watch it).
    pub overflow_reruns: usize,
}

impl Gpu {
    pub fn new(adapter: wgpu::Adapter) -> Result<Gpu> {
        let ctx = Context::new(adapter)?;
        let half = crate::cpu::orient::disk_half_widths();
        let dirs = crate::cpu::orient::bin_directions();
        let mut tables = vec![0i32; 32 + 2 * dirs.len()];
        tables[..half.len()].copy_from_slice(&half);
        for (b, &(c, s)) in dirs.iter().enumerate() {
            tables[32 + 2 * b] = c;
            tables[33 + 2 * b] = s;
        }
        let pattern: Vec<u32> = crate::features::pattern::Pattern::standard()
            .rotated
            .iter()
            .flat_map(|t| t.iter())
            .map(|p| u32::from_le_bytes([p[0] as u8, p[1] as u8, p[2] as u8, p[3] as u8]))
            .collect();
        let mk = |bytes: &[u8], label: &str| {
            let b = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).next_multiple_of(4).max(16),
                usage: WORK,
                mapped_at_creation: false,
            });
            ctx.queue.write_buffer(&b, 0, bytes);
            b
        };
        let statics = Statics {
            orient_tables: mk(bytemuck::cast_slice(&tables), "orient tables"),
            pattern: mk(bytemuck::cast_slice(&pattern), "pattern"),
            dummy: mk(&[0u8; 16], "dummy"),
        };
        Ok(Gpu {
            ctx,
            res: Resources::default(),
            statics,
            timings: Vec::new(),
            initial_capacity: None,
            overflow_reruns: 0,
        })
    }

    pub(crate) fn release(&mut self, bufs: impl IntoIterator<Item = wgpu::Buffer>) {
        for b in bufs {
            self.res.pool.put(b);
        }
    }

    pub(crate) fn add_timings(&mut self, t: &[(&'static str, f64)]) {
        for (label, ms) in t {
            match self.timings.iter_mut().find(|(l, _)| l == label) {
                Some((_, v)) => *v += ms,
                None => self.timings.push((label.to_string(), *ms)),
            }
        }
    }

    /// GPU time per stage (from timestamp queries) accumulated since the last call; empty when
    /// the adapter has no timestamp queries.
    pub fn take_timings(&mut self) -> Vec<(String, f64)> {
        std::mem::take(&mut self.timings)
    }

    /// Whether a run's GPU errors escaped every error scope (then results are not trusted).
    pub(crate) fn check_uncaptured(&self) -> Result<()> {
        let mut v = self
            .ctx
            .uncaptured
            .lock()
            .map_err(|_| Error::Processing("GPU error log poisoned".into()))?;
        if v.is_empty() {
            return Ok(());
        }
        let msg = v.join("; ");
        v.clear();
        Err(Error::Processing(format!("GPU error: {msg}")))
    }
}

/// The wgpu backend.
pub struct GpuBackend {
    gpu: Mutex<Gpu>,
    adapter: String,
}

impl GpuBackend {
    /// Opens the best adapter the policy allows (see [`context::choose_adapter`]).
    pub fn new(policy: AdapterPolicy) -> Result<GpuBackend> {
        let adapter = context::choose_adapter(policy).map_err(Error::InvalidInput)?;
        Self::with_adapter(adapter)
    }

    /// Any adapter, software ones included: what `--backend gpu` and the tests use.
    pub fn any() -> Result<GpuBackend> {
        Self::new(AdapterPolicy::Any)
    }

    pub fn with_adapter(adapter: wgpu::Adapter) -> Result<GpuBackend> {
        let name = describe_adapter(&adapter.get_info());
        Ok(GpuBackend {
            gpu: Mutex::new(Gpu::new(adapter)?),
            adapter: name,
        })
    }

    /// Runs `f` with the device state locked.
    pub fn with<T>(&self, f: impl FnOnce(&mut Gpu) -> Result<T>) -> Result<T> {
        let mut g = self.gpu.lock().map_err(|_| {
            Error::Processing("GPU backend state poisoned by an earlier panic".into())
        })?;
        let r = f(&mut g);
        let u = g.check_uncaptured();
        let r = r?;
        u?;
        Ok(r)
    }

    /// Whether the device writes timestamps (GPU stage timings are available).
    pub fn has_timestamps(&self) -> bool {
        self.gpu.lock().map(|g| g.ctx.timestamps).unwrap_or(false)
    }
}

impl Backend for GpuBackend {
    fn kind(&self) -> BackendKind {
        BackendKind::Gpu
    }

    fn adapter(&self) -> String {
        self.adapter.clone()
    }

    fn features(&self, img: &Gray8, opts: &DetectorOptions) -> Result<Features> {
        self.with(|g| features::detect_and_describe(g, img, opts))
    }

    fn compose(
        &self,
        thermal: &Gray8,
        rgb: &Rgb8,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite> {
        self.with(|g| g.compose(thermal, rgb, h_inv, lut, weights))
    }

    fn stage_timings(&self) -> Vec<(String, f64)> {
        self.gpu
            .lock()
            .map(|mut g| g.take_timings())
            .unwrap_or_default()
    }
}
