//! One submission: recorded passes, clears and copies, then a single `queue.submit` and the
//! read-backs. Recording first lets the parameter arena be sized and written once, and lets each
//! pass carry a begin/end timestamp pair when the device supports them.
//!
//! [`Batch::start`] submits and returns an [`InFlight`] without waiting; [`InFlight::wait`] waits
//! for that submission alone and reads it back. Everything a submission touches (work buffers,
//! its parameter arena, its query set, its staging buffers) is checked out for it alone and
//! returned to [`Resources`] only after its read-back, so any number of submissions from any
//! threads can be in flight at once without sharing a byte (docs/GPU.md, Submissions).
use super::context::{Context, Kernel};
use super::pool::BufferPool;
use super::Gpu;
use crate::{Error, Result};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex, MutexGuard};
use std::time::Duration;

/// What submissions draw on, shared by every thread: the buffer pool and free query sets. Each
/// lock is held only to take or return an item, never across recording or waiting.
#[derive(Default)]
pub struct Resources {
    pool: Mutex<BufferPool>,
    /// Free timestamp query sets with their query counts; one per submission in flight.
    queries: Mutex<Vec<(u32, wgpu::QuerySet)>>,
    /// Submissions started and not yet waited for, and the most there ever were at once.
    in_flight: AtomicUsize,
    peak_in_flight: AtomicUsize,
}

/// Counts one submission in flight for as long as it lives.
struct FlightToken<'a>(&'a Resources);

impl<'a> FlightToken<'a> {
    fn new(res: &'a Resources) -> Self {
        let now = res.in_flight.fetch_add(1, Ordering::SeqCst) + 1;
        res.peak_in_flight.fetch_max(now, Ordering::SeqCst);
        FlightToken(res)
    }
}

impl Drop for FlightToken<'_> {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::SeqCst);
    }
}

/// A poisoned lock only means another thread panicked while holding it; the free lists are
/// valid after any partial operation, so their contents stay usable.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Resources {
    /// A pooled buffer of at least `size` bytes with exactly `usage`, checked out to the caller.
    pub fn get(&self, device: &wgpu::Device, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        lock(&self.pool).get(device, size, usage)
    }

    /// Returns a buffer once no submission in flight uses it.
    pub fn put(&self, buf: wgpu::Buffer) {
        lock(&self.pool).put(buf)
    }

    /// Buffers created since the backend was opened (reuse and boundedness tests watch it).
    pub fn created(&self) -> usize {
        lock(&self.pool).created
    }

    fn take_queries(&self, device: &wgpu::Device, needed: u32) -> Option<(u32, wgpu::QuerySet)> {
        if needed > wgpu::QUERY_SET_MAX_QUERIES {
            return None;
        }
        let mut free = lock(&self.queries);
        // Best fit, so a small submission does not hold the set a large one needs.
        let best = (free.iter().enumerate())
            .filter(|(_, (n, _))| *n >= needed)
            .min_by_key(|(_, (n, _))| *n)
            .map(|(i, _)| i);
        if let Some(i) = best {
            return Some(free.swap_remove(i));
        }
        drop(free);
        let count = needed.next_power_of_two().min(wgpu::QUERY_SET_MAX_QUERIES);
        let set = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("irfuse timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count,
        });
        Some((count, set))
    }

    fn put_queries(&self, q: (u32, wgpu::QuerySet)) {
        lock(&self.queries).push(q);
    }

    /// The most submissions that were ever in flight at once (1 means nothing overlapped).
    pub fn peak_in_flight(&self) -> usize {
        self.peak_in_flight.load(Ordering::SeqCst)
    }

    /// Query sets created and now free (a test checks they are reused, not made per submission).
    pub fn free_query_sets(&self) -> usize {
        lock(&self.queries).len()
    }
}

struct Dispatch<'a> {
    kernel: &'a Kernel,
    params: Vec<u8>,
    buffers: Vec<wgpu::Buffer>,
    groups: (u32, u32),
}

enum Step<'a> {
    Pass {
        label: &'static str,
        dispatches: Vec<Dispatch<'a>>,
    },
    Clear(wgpu::Buffer),
    Copy {
        src: wgpu::Buffer,
        src_off: u64,
        dst: wgpu::Buffer,
        dst_off: u64,
        size: u64,
    },
}

pub struct Batch<'a> {
    ctx: &'a Context,
    steps: Vec<Step<'a>>,
    reads: Vec<(wgpu::Buffer, u64, u64)>,
}

/// Workgroups for `threads` invocations of a 256-wide 1-D kernel, folded into 2-D so that no
/// dimension exceeds the 65535 limit (the shaders' `linear_id` unfolds it).
pub fn groups_1d(threads: usize, width: u32) -> (u32, u32) {
    let total = threads.div_ceil(width as usize);
    if total == 0 {
        return (0, 0);
    }
    let x = total.min(65535);
    (x as u32, total.div_ceil(x) as u32)
}

/// Timings of the passes of one submission: (label, milliseconds), in pass order.
pub type PassTimings = Vec<(&'static str, f64)>;

impl<'a> Batch<'a> {
    pub fn new(ctx: &'a Context) -> Self {
        Batch {
            ctx,
            steps: Vec::new(),
            reads: Vec::new(),
        }
    }

    /// Starts a pass; the dispatches that follow go into it (and into its timestamp pair).
    pub fn pass(&mut self, label: &'static str) {
        self.steps.push(Step::Pass {
            label,
            dispatches: Vec::new(),
        });
    }

    /// Records a dispatch of `kernel` with `params` at binding 0 and `buffers` at 1, 2, …
    pub fn dispatch<P: bytemuck::Pod>(
        &mut self,
        kernel: &'a Kernel,
        params: &P,
        buffers: &[&wgpu::Buffer],
        groups: (u32, u32),
    ) {
        if groups.0 == 0 || groups.1 == 0 {
            return;
        }
        if !matches!(self.steps.last(), Some(Step::Pass { .. })) {
            self.pass(kernel.name);
        }
        if let Some(Step::Pass { dispatches, .. }) = self.steps.last_mut() {
            dispatches.push(Dispatch {
                kernel,
                params: bytemuck::bytes_of(params).to_vec(),
                buffers: buffers.iter().map(|b| (*b).clone()).collect(),
                groups,
            });
        }
    }

    /// Zeroes a whole buffer.
    pub fn clear(&mut self, buf: &wgpu::Buffer) {
        self.steps.push(Step::Clear(buf.clone()));
    }

    pub fn copy(
        &mut self,
        src: &wgpu::Buffer,
        src_off: u64,
        dst: &wgpu::Buffer,
        dst_off: u64,
        size: u64,
    ) {
        if size > 0 {
            self.steps.push(Step::Copy {
                src: src.clone(),
                src_off,
                dst: dst.clone(),
                dst_off,
                size,
            });
        }
    }

    /// Asks for `size` bytes of `buf` from `offset` back after the submission; returns the index
    /// of those bytes in [`Batch::submit`]'s answer.
    pub fn read(&mut self, buf: &wgpu::Buffer, offset: u64, size: u64) -> usize {
        self.reads.push((buf.clone(), offset, size));
        self.reads.len() - 1
    }

    /// Submits everything, waits for this submission, and returns the read-backs and per-pass
    /// GPU timings (empty when the device has no timestamp queries).
    pub fn submit(self, g: &'a Gpu) -> Result<(Vec<Vec<u8>>, PassTimings)> {
        self.start(g)?.wait()
    }

    /// Writes the parameters, records and submits; returns without waiting for the GPU.
    pub fn start(self, g: &'a Gpu) -> Result<InFlight<'a>> {
        let ctx = self.ctx;
        let res = &g.res;
        let dev = &ctx.device;
        // Error scopes are per thread in wgpu, so concurrent submissions keep their errors apart.
        let oom = dev.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = dev.push_error_scope(wgpu::ErrorFilter::Validation);

        let align = ctx.uniform_align;
        let mut params = Vec::new();
        let mut passes = 0u32;
        for s in &self.steps {
            if let Step::Pass { dispatches, .. } = s {
                passes += 1;
                for d in dispatches {
                    params.resize(params.len().next_multiple_of(align as usize), 0);
                    params.extend_from_slice(&d.params);
                }
            }
        }
        params.resize(
            params
                .len()
                .next_multiple_of(align as usize)
                .max(align as usize),
            0,
        );
        // This submission's own arena: a second submission in flight never overwrites it.
        let arena = res.get(
            dev,
            params.len() as u64,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        ctx.queue.write_buffer(&arena, 0, &params);

        let queries = if ctx.timestamps && passes > 0 {
            res.take_queries(dev, 2 * passes)
        } else {
            None
        };

        let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("irfuse batch"),
        });
        let mut labels = Vec::new();
        let mut slot = 0u64;
        for s in &self.steps {
            match s {
                Step::Pass { label, dispatches } => {
                    let q = labels.len() as u32;
                    labels.push(*label);
                    let tw = queries
                        .as_ref()
                        .map(|(_, qs)| wgpu::ComputePassTimestampWrites {
                            query_set: qs,
                            beginning_of_pass_write_index: Some(2 * q),
                            end_of_pass_write_index: Some(2 * q + 1),
                        });
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some(label),
                        timestamp_writes: tw,
                    });
                    for d in dispatches {
                        let mut entries = vec![wgpu::BindGroupEntry {
                            binding: 0,
                            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                buffer: &arena,
                                offset: slot * align,
                                size: std::num::NonZeroU64::new(d.params.len() as u64),
                            }),
                        }];
                        slot += 1;
                        for (i, b) in d.buffers.iter().enumerate() {
                            entries.push(wgpu::BindGroupEntry {
                                binding: i as u32 + 1,
                                resource: b.as_entire_binding(),
                            });
                        }
                        let bg = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                            label: Some(d.kernel.name),
                            layout: &d.kernel.layout,
                            entries: &entries,
                        });
                        pass.set_pipeline(&d.kernel.pipeline);
                        pass.set_bind_group(0, &bg, &[]);
                        pass.dispatch_workgroups(d.groups.0, d.groups.1, 1);
                    }
                }
                Step::Clear(b) => enc.clear_buffer(b, 0, None),
                Step::Copy {
                    src,
                    src_off,
                    dst,
                    dst_off,
                    size,
                } => enc.copy_buffer_to_buffer(src, *src_off, dst, *dst_off, Some(*size)),
            }
        }

        let map_usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let mut staging = Vec::with_capacity(self.reads.len());
        for (src, off, size) in &self.reads {
            let padded = size.next_multiple_of(4).max(4);
            let st = res.get(dev, padded, map_usage);
            enc.copy_buffer_to_buffer(src, *off, &st, 0, Some(padded));
            staging.push((st, *size));
        }
        let timestamps = queries.map(|queries| {
            let n = 2 * labels.len() as u64;
            let resolve = res.get(
                dev,
                8 * n,
                wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            );
            let st = res.get(dev, 8 * n, map_usage);
            enc.resolve_query_set(&queries.1, 0..n as u32, &resolve, 0);
            enc.copy_buffer_to_buffer(&resolve, 0, &st, 0, Some(8 * n));
            Timestamps {
                queries,
                resolve,
                staging: st,
                labels,
            }
        });
        let index = ctx.queue.submit([enc.finish()]);
        let token = FlightToken::new(res);

        // Each map reports on the channel; the callback may run on whichever thread's poll
        // finds the submission done, so `wait` counts reports rather than trusting its own poll.
        let (tx, mapped) = mpsc::channel();
        let mut maps = 0;
        let ts_map = timestamps
            .as_ref()
            .map(|t| (&t.staging, t.labels.len() as u64 * 16));
        for (st, size) in staging
            .iter()
            .map(|(b, s)| (b, s.next_multiple_of(4).max(4)))
            .chain(ts_map)
        {
            let tx = tx.clone();
            st.slice(0..size).map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r.is_ok());
            });
            maps += 1;
        }
        drop(tx);
        let verr = pollster::block_on(validation.pop());
        let merr = pollster::block_on(oom.pop());
        if let Some(e) = verr.or(merr) {
            return Err(Error::Processing(format!("GPU error: {e}")));
        }
        Ok(InFlight {
            g,
            _token: token,
            index,
            staging,
            timestamps,
            arena,
            mapped,
            maps,
        })
    }
}

struct Timestamps {
    queries: (u32, wgpu::QuerySet),
    resolve: wgpu::Buffer,
    staging: wgpu::Buffer,
    labels: Vec<&'static str>,
}

/// A submitted batch whose read-backs are still on the device. Dropping it without
/// [`InFlight::wait`] (an error elsewhere) drops its buffers instead of pooling them, which is
/// always safe: wgpu keeps them alive until the GPU is done with them.
pub struct InFlight<'a> {
    g: &'a Gpu,
    _token: FlightToken<'a>,
    index: wgpu::SubmissionIndex,
    staging: Vec<(wgpu::Buffer, u64)>,
    timestamps: Option<Timestamps>,
    arena: wgpu::Buffer,
    mapped: mpsc::Receiver<bool>,
    maps: usize,
}

impl InFlight<'_> {
    /// Waits for this submission (not for later ones), then reads back and returns its buffers.
    pub fn wait(self) -> Result<(Vec<Vec<u8>>, PassTimings)> {
        let g = self.g;
        let ctx = &g.ctx;
        let dev = &ctx.device;
        dev.poll(wgpu::PollType::Wait {
            submission_index: Some(self.index),
            timeout: None,
        })
        .map_err(|e| Error::Processing(format!("GPU wait failed: {e}")))?;
        let mut all_mapped = true;
        for _ in 0..self.maps {
            loop {
                match self.mapped.recv_timeout(Duration::from_millis(20)) {
                    Ok(ok) => {
                        all_mapped &= ok;
                        break;
                    }
                    // Another thread's poll may be about to run the callback; polling here
                    // runs it ourselves if nobody else does.
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        dev.poll(wgpu::PollType::Poll)
                            .map_err(|e| Error::Processing(format!("GPU wait failed: {e}")))?;
                    }
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        return Err(Error::Processing(
                            "GPU read-back was dropped before it mapped".into(),
                        ))
                    }
                }
            }
        }
        if !all_mapped {
            return Err(Error::Processing("GPU read-back failed to map".into()));
        }
        let mut out = Vec::with_capacity(self.staging.len());
        for (st, size) in self.staging {
            {
                let view = st
                    .slice(0..size.next_multiple_of(4).max(4))
                    .get_mapped_range()
                    .map_err(|e| Error::Processing(format!("GPU read-back: {e}")))?;
                out.push(view[..size as usize].to_vec());
            }
            st.unmap();
            g.res.put(st);
        }
        let mut timings = Vec::new();
        if let Some(t) = self.timestamps {
            let n = 2 * t.labels.len() as u64;
            {
                let view = t
                    .staging
                    .slice(0..8 * n)
                    .get_mapped_range()
                    .map_err(|e| Error::Processing(format!("GPU timestamps: {e}")))?;
                // Parsed bytewise: a mapped range is not guaranteed to be 8-byte aligned.
                let ticks: Vec<u64> = view
                    .chunks_exact(8)
                    .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                    .collect();
                for (i, l) in t.labels.iter().enumerate() {
                    let dt = ticks[2 * i + 1].saturating_sub(ticks[2 * i]);
                    timings.push((*l, dt as f64 * ctx.timestamp_period * 1e-6));
                }
            }
            t.staging.unmap();
            g.res.put(t.staging);
            g.res.put(t.resolve);
            g.res.put_queries(t.queries);
        }
        g.res.put(self.arena);
        Ok((out, timings))
    }
}
