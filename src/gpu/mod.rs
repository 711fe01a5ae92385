//! The GPU backend: every per-pixel stage as a WGSL compute shader on wgpu, bit-exact against the
//! CPU reference in `crate::cpu` for the integer stages (docs/GPU.md gives the design: buffers,
//! exactness strategy per kernel, the compaction overflow rule, timing).
//!
//! The device, pipelines and bind-group layouts are created once in [`GpuBackend::new`]; work
//! buffers come from a pool keyed by size and are reused across frames. A `features` call is two
//! submissions (detection, then orientation + description), reading back only the compacted
//! candidates, the orientation bins and the descriptors. Calls from several threads run at once:
//! each waits for its own submissions only, so one pair's upload, kernels and read-back overlap
//! another's.

pub mod batch;
pub mod compose;
pub mod context;
pub mod dense;
pub mod features;
pub mod frame;
pub mod params;
pub mod plan;
pub mod pool;
pub mod shaders;
pub mod stages;

use crate::backend::{Backend, BackendKind, Composite, DeviceFrame};
use crate::compose::OverlayStats;
use crate::cpu::blend::BlendParams;
use crate::cpu::dense_field::{DstField, Field};
use crate::cpu::dense_terms::{Eval, Frame, Sums};
use crate::features::{DetectorOptions, Features};
use crate::image::{Gray8, Rgb8};
use crate::{Error, Result};
use batch::Resources;
use context::{AdapterPolicy, Context};
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::thread::ThreadId;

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

/// The device and everything submissions share. Every method takes `&self`: the device and queue
/// are internally synchronised, and the shared free lists ([`Resources`]) and timing accounts are
/// locked only to take or return an item, so callers on different threads record, submit and
/// wait for their own submissions at the same time (docs/GPU.md, Submissions).
pub struct Gpu {
    pub ctx: Context,
    pub res: Resources,
    pub(crate) statics: Statics,
    /// GPU milliseconds per stage, per calling thread, since that thread's last
    /// [`Gpu::take_timings`]: a batch worker gets its own pair's device time, not its
    /// neighbours'.
    timings: Mutex<HashMap<ThreadId, Vec<(String, f64)>>>,
    /// Candidate-buffer capacity per level before the overflow rule; None = the default rule.
    pub initial_capacity: Option<usize>,
    /// How many levels needed the overflow re-run (tests watch it).
    overflow_reruns: AtomicUsize,
    /// Dispatch and buffer limits of `dense_terms`; None = the device's (tests narrow them).
    pub dense_limits: Option<dense::DenseLimits>,
}

/// Threads whose timings are kept at once; beyond it, accounts of other threads (most likely
/// ended ones that never collected them) are dropped, so thread churn cannot grow the map.
const MAX_TIMING_THREADS: usize = 256;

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
        let pattern: Vec<u32> = crate::cpu::pattern::Pattern::standard()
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
            timings: Mutex::new(HashMap::new()),
            initial_capacity: None,
            overflow_reruns: AtomicUsize::new(0),
            dense_limits: None,
        })
    }

    pub(crate) fn release(&self, bufs: impl IntoIterator<Item = wgpu::Buffer>) {
        for b in bufs {
            self.res.put(b);
        }
    }

    pub(crate) fn add_timings(&self, t: &[(&'static str, f64)]) {
        if t.is_empty() {
            return;
        }
        let me = std::thread::current().id();
        let mut all = self.timings.lock().unwrap_or_else(|e| e.into_inner());
        if all.len() >= MAX_TIMING_THREADS && !all.contains_key(&me) {
            all.clear();
        }
        let mine = all.entry(me).or_default();
        for (label, ms) in t {
            match mine.iter_mut().find(|(l, _)| l == label) {
                Some((_, v)) => *v += ms,
                None => mine.push((label.to_string(), *ms)),
            }
        }
    }

    /// GPU time per stage (from timestamp queries) of the work this thread submitted since its
    /// last call; empty when the adapter has no timestamp queries.
    pub fn take_timings(&self) -> Vec<(String, f64)> {
        let me = std::thread::current().id();
        let mut all = self.timings.lock().unwrap_or_else(|e| e.into_inner());
        all.remove(&me).unwrap_or_default()
    }

    pub(crate) fn count_overflow_reruns(&self, n: usize) {
        self.overflow_reruns.fetch_add(n, Ordering::Relaxed);
    }

    /// Levels that needed the compaction overflow re-run since the backend was opened.
    pub fn overflow_reruns(&self) -> usize {
        self.overflow_reruns.load(Ordering::Relaxed)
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
        Err(Error::GpuFailed(format!("GPU error: {msg}")))
    }
}

/// A copy of `e` for each image of a failed many-image call, keeping its exit-code class.
fn same_kind(e: &Error) -> Error {
    match e {
        Error::InvalidInput(m) => Error::InvalidInput(m.clone()),
        Error::Processing(m) => Error::Processing(m.clone()),
        Error::GpuUnavailable(m) => Error::GpuUnavailable(m.clone()),
        Error::GpuFailed(m) => Error::GpuFailed(m.clone()),
        other => Error::Processing(other.to_string()),
    }
}

/// The wgpu backend. Shared by reference between threads; concurrent calls overlap on the GPU.
pub struct GpuBackend {
    gpu: Gpu,
    adapter: String,
}

impl GpuBackend {
    /// Opens the best adapter the policy allows (see [`context::choose_adapter`]).
    pub fn new(policy: AdapterPolicy) -> Result<GpuBackend> {
        let adapter = context::choose_adapter(policy).map_err(Error::GpuUnavailable)?;
        Self::with_adapter(adapter)
    }

    /// Any adapter, software ones included: what `--backend gpu` and the tests use.
    pub fn any() -> Result<GpuBackend> {
        Self::new(AdapterPolicy::Any)
    }

    pub fn with_adapter(adapter: wgpu::Adapter) -> Result<GpuBackend> {
        let name = describe_adapter(&adapter.get_info());
        Ok(GpuBackend {
            gpu: Gpu::new(adapter)?,
            adapter: name,
        })
    }

    /// Runs `f` on the device state inside this thread's own error scopes, so a GPU error of
    /// this call (an allocation outside a submission included) fails this call and no other.
    pub fn with<T>(&self, f: impl FnOnce(&Gpu) -> Result<T>) -> Result<T> {
        let dev = &self.gpu.ctx.device;
        let oom = dev.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        let r = f(&self.gpu);
        let verr = pollster::block_on(validation.pop());
        let merr = pollster::block_on(oom.pop());
        let u = self.gpu.check_uncaptured();
        let r = r?;
        if let Some(e) = verr.or(merr) {
            return Err(Error::GpuFailed(format!("GPU error: {e}")));
        }
        u?;
        Ok(r)
    }

    /// The device state for settings such as [`Gpu::initial_capacity`].
    pub fn gpu_mut(&mut self) -> &mut Gpu {
        &mut self.gpu
    }

    /// Whether the device writes timestamps (GPU stage timings are available).
    pub fn has_timestamps(&self) -> bool {
        self.gpu.ctx.timestamps
    }
}

impl Backend for GpuBackend {
    fn kind(&self) -> BackendKind {
        BackendKind::Gpu
    }

    fn adapter(&self) -> String {
        self.adapter.clone()
    }

    fn gray(&self, rgb: &Rgb8) -> Result<Gray8> {
        self.with(|g| g.gray(rgb))
    }

    fn features(&self, img: &Gray8, opts: &DetectorOptions) -> Result<Features> {
        self.with(|g| features::detect_and_describe(g, img, opts))
    }

    fn features_many(&self, imgs: &[&Gray8], opts: &DetectorOptions) -> Vec<Result<Features>> {
        match self.with(|g| Ok(features::detect_and_describe_many(g, imgs, opts))) {
            Ok(v) => v,
            // An error outside every submission (e.g. an allocation) fails the whole call.
            Err(e) => imgs.iter().map(|_| Err(same_kind(&e))).collect(),
        }
    }

    fn features_many_on(
        &self,
        imgs: &[(&Gray8, Option<&DeviceFrame>)],
        opts: &DetectorOptions,
    ) -> Vec<Result<Features>> {
        // The gray frame a device frame kept (and only when it is these bytes) is read in
        // place; every other image is uploaded as by `features_many`.
        let kept: Vec<Option<wgpu::Buffer>> = imgs
            .iter()
            .map(|(img, f)| f.and_then(|f| frame::kept_gray(f, img)))
            .collect();
        let on: Vec<(&Gray8, Option<&wgpu::Buffer>)> = imgs
            .iter()
            .zip(&kept)
            .map(|((img, _), k)| (*img, k.as_ref()))
            .collect();
        match self.with(|g| Ok(features::detect_and_describe_many_on(g, &on, opts))) {
            Ok(v) => v,
            Err(e) => imgs.iter().map(|_| Err(same_kind(&e))).collect(),
        }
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

    fn dense_terms(
        &self,
        src: &Field,
        dst: &DstField,
        frame: &Frame,
        evals: &[Eval],
    ) -> Result<Vec<Sums>> {
        self.with(|g| g.dense_terms(src, dst, frame, evals))
    }

    fn upload_frame<'a>(&self, rgb: &'a Rgb8) -> Result<DeviceFrame<'a>> {
        self.upload_frame_impl(rgb)
    }

    fn gray_frame(&self, frame: &DeviceFrame) -> Result<Gray8> {
        self.gray_frame_impl(frame)
    }

    fn gray_frame_kept(&self, frame: &DeviceFrame) -> Result<Gray8> {
        self.gray_frame_kept_impl(frame)
    }

    fn compose_frame(
        &self,
        thermal: &Gray8,
        frame: &DeviceFrame,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite> {
        self.compose_frame_impl(thermal, frame, h_inv, lut, weights)
    }

    fn release_frame(&self, frame: DeviceFrame) {
        self.release_frame_impl(frame)
    }

    fn stage_timings(&self) -> Vec<(String, f64)> {
        self.gpu.take_timings()
    }
}
