//! One submission: recorded passes, clears and copies, then a single `queue.submit`, one wait and
//! the read-backs. Recording first lets the parameter arena be sized and written once, and lets
//! each pass carry a begin/end timestamp pair when the device supports them.
use super::context::{Context, Kernel};
use super::pool::BufferPool;
use crate::{Error, Result};

/// What a submission needs beyond the context: reused across submissions and frames.
#[derive(Default)]
pub struct Resources {
    pub pool: BufferPool,
    /// Uniform arena: one `Context::uniform_align` slot per dispatch.
    arena: Option<wgpu::Buffer>,
    queries: Option<wgpu::QuerySet>,
    query_capacity: u32,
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

    /// Submits everything, waits, and returns the read-backs and per-pass GPU timings (empty
    /// when the device has no timestamp queries).
    pub fn submit(self, res: &mut Resources) -> Result<(Vec<Vec<u8>>, PassTimings)> {
        let ctx = self.ctx;
        let dev = &ctx.device;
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
        if res
            .arena
            .as_ref()
            .map_or(true, |a| a.size() < params.len() as u64)
        {
            res.arena = Some(dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("irfuse params"),
                size: (params.len() as u64).next_power_of_two(),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let arena = res
            .arena
            .clone()
            .ok_or_else(|| Error::Processing("no arena".into()))?;
        ctx.queue.write_buffer(&arena, 0, &params);

        let timed = ctx.timestamps && passes > 0;
        if timed && res.query_capacity < 2 * passes {
            let count = (2 * passes)
                .next_power_of_two()
                .min(wgpu::QUERY_SET_MAX_QUERIES);
            res.queries = Some(dev.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("irfuse timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count,
            }));
            res.query_capacity = count;
        }
        let timed = timed && res.query_capacity >= 2 * passes;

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
                    let tw = if timed {
                        res.queries
                            .as_ref()
                            .map(|qs| wgpu::ComputePassTimestampWrites {
                                query_set: qs,
                                beginning_of_pass_write_index: Some(2 * q),
                                end_of_pass_write_index: Some(2 * q + 1),
                            })
                    } else {
                        None
                    };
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
        let mut staging = Vec::with_capacity(self.reads.len() + 1);
        for (src, off, size) in &self.reads {
            let padded = size.next_multiple_of(4).max(4);
            let st = res.pool.get(dev, padded, map_usage);
            enc.copy_buffer_to_buffer(src, *off, &st, 0, Some(padded));
            staging.push((st, *size));
        }
        let n_ts = 2 * labels.len() as u64;
        let mut ts_buffers = None;
        if timed {
            if let Some(qs) = res.queries.as_ref() {
                let resolve = res.pool.get(
                    dev,
                    8 * n_ts,
                    wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                );
                let st = res.pool.get(dev, 8 * n_ts, map_usage);
                enc.resolve_query_set(qs, 0..n_ts as u32, &resolve, 0);
                enc.copy_buffer_to_buffer(&resolve, 0, &st, 0, Some(8 * n_ts));
                ts_buffers = Some((resolve, st));
            }
        }
        ctx.queue.submit([enc.finish()]);

        let mut all: Vec<(wgpu::Buffer, u64)> = staging.clone();
        if let Some((_, st)) = &ts_buffers {
            all.push((st.clone(), 8 * n_ts));
        }
        let failed = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        for (st, size) in &all {
            let f = failed.clone();
            st.slice(0..size.next_multiple_of(4).max(4))
                .map_async(wgpu::MapMode::Read, move |r| {
                    if r.is_err() {
                        f.store(true, std::sync::atomic::Ordering::SeqCst);
                    }
                });
        }
        dev.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Processing(format!("GPU wait failed: {e}")))?;
        let verr = pollster::block_on(validation.pop());
        let merr = pollster::block_on(oom.pop());
        if let Some(e) = verr.or(merr) {
            return Err(Error::Processing(format!("GPU error: {e}")));
        }
        if failed.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(Error::Processing("GPU read-back failed to map".into()));
        }
        let mut out = Vec::with_capacity(staging.len());
        for (st, size) in staging {
            {
                let view = st
                    .slice(0..size.next_multiple_of(4).max(4))
                    .get_mapped_range()
                    .map_err(|e| Error::Processing(format!("GPU read-back: {e}")))?;
                out.push(view[..size as usize].to_vec());
            }
            st.unmap();
            res.pool.put(st);
        }
        let mut timings = Vec::new();
        if let Some((resolve, st)) = ts_buffers {
            {
                let view = st
                    .slice(0..8 * n_ts)
                    .get_mapped_range()
                    .map_err(|e| Error::Processing(format!("GPU timestamps: {e}")))?;
                // Parsed bytewise: a mapped range is not guaranteed to be 8-byte aligned.
                let ticks: Vec<u64> = view
                    .chunks_exact(8)
                    .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                    .collect();
                for (i, l) in labels.iter().enumerate() {
                    let dt = ticks[2 * i + 1].saturating_sub(ticks[2 * i]);
                    timings.push((*l, dt as f64 * ctx.timestamp_period * 1e-6));
                }
            }
            st.unmap();
            res.pool.put(st);
            res.pool.put(resolve);
        }
        Ok((out, timings))
    }
}
