//! Each stage as a recorder (adds its dispatch to a [`Batch`]) and as a standalone call that
//! mirrors the CPU reference's signature, so tests can compare every stage on its own.
use super::batch::{groups_1d, Batch};
use super::context::Context;
use super::params::{GpuCandidate, ImageParams};
use super::{Gpu, WORK};
use crate::cpu::describe::Descriptor;
use crate::cpu::fast::CircleRule;
use crate::cpu::nms::Candidate;
use crate::cpu::orient::PATCH_RADIUS;
use crate::image::{Gray8, Rgb8};
use crate::{Error, Result};

/// Words holding `n` packed bytes.
pub fn words8(n: usize) -> usize {
    n.div_ceil(4)
}

/// Words holding `n` packed u16s.
pub fn words16(n: usize) -> usize {
    n.div_ceil(2)
}

/// A pooled work buffer holding `bytes`, zero-padded to a whole word, checked out to the caller.
pub fn upload(g: &Gpu, bytes: &[u8]) -> wgpu::Buffer {
    upload_padded(g, bytes, bytes.len().next_multiple_of(4))
}

/// A pooled work buffer holding `bytes` then zeros up to `len` bytes (a multiple of 4). The
/// frame is written straight from the caller's slice: only the last partial word is copied.
pub fn upload_padded(g: &Gpu, bytes: &[u8], len: usize) -> wgpu::Buffer {
    let ctx = &g.ctx;
    let len = len.max(bytes.len()).next_multiple_of(4);
    let buf = g.res.get(&ctx.device, len as u64, WORK);
    let whole = bytes.len() / 4 * 4;
    if whole > 0 {
        ctx.queue.write_buffer(&buf, 0, &bytes[..whole]);
    }
    if whole < len {
        let mut tail = vec![0u8; len - whole];
        tail[..bytes.len() - whole].copy_from_slice(&bytes[whole..]);
        ctx.queue.write_buffer(&buf, whole as u64, &tail);
    }
    buf
}

/// An RGB frame as the kernels read it: whole 12-byte groups (4 pixels), zero-padded.
pub fn upload_rgb(g: &Gpu, rgb: &Rgb8) -> wgpu::Buffer {
    upload_padded(g, &rgb.data, 12 * words8(rgb.width * rgb.height))
}

/// A pooled work buffer of at least `bytes` bytes (at least one word); contents unspecified.
pub fn scratch(g: &Gpu, bytes: usize) -> wgpu::Buffer {
    g.res.get(&g.ctx.device, bytes.max(4) as u64, WORK)
}

/// Rejects sizes whose buffers or coordinates the kernels cannot address.
pub fn check_size(ctx: &Context, w: usize, h: usize, bytes_per_px: usize) -> Result<()> {
    let max = ctx
        .limits
        .max_storage_buffer_binding_size
        .min(ctx.limits.max_buffer_size);
    let bytes = (w as u64) * (h as u64) * bytes_per_px as u64;
    if w > 65535 || h > 65535 || bytes + 16 > max {
        return Err(Error::InvalidInput(format!(
            "{w}x{h} image is too large for the GPU backend (at most 65535 px a side and {max} bytes a buffer)"
        )));
    }
    Ok(())
}

fn check_plane(img: &Gray8) -> Result<()> {
    if img.data.len() != img.width * img.height {
        return Err(Error::InvalidInput(format!(
            "gray image buffer holds {} bytes for {}x{}",
            img.data.len(),
            img.width,
            img.height
        )));
    }
    Ok(())
}

fn params(w: usize, h: usize) -> ImageParams {
    ImageParams {
        src_w: w as u32,
        src_h: h as u32,
        dst_w: w as u32,
        dst_h: h as u32,
        ..Default::default()
    }
}

pub fn rec_gray<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    rgb: &wgpu::Buffer,
    out: &wgpu::Buffer,
    w: usize,
    h: usize,
) {
    b.dispatch(
        &ctx.kernels.gray,
        &params(w, h),
        &[rgb, out],
        groups_1d(words8(w * h), 256),
    );
}

#[allow(clippy::too_many_arguments)]
pub fn rec_halve<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    dummy: &wgpu::Buffer,
    src: &wgpu::Buffer,
    s: (usize, usize),
    dst: &wgpu::Buffer,
    d: (usize, usize),
) {
    let p = ImageParams {
        src_w: s.0 as u32,
        src_h: s.1 as u32,
        dst_w: d.0 as u32,
        dst_h: d.1 as u32,
        ..Default::default()
    };
    b.dispatch(
        &ctx.kernels.halve,
        &p,
        &[src, dummy, dst],
        groups_1d(words8(d.0 * d.1), 256),
    );
}

/// Bilinear resample; `tables` holds the packed x table at word `offs.0`, the y table at `offs.1`.
#[allow(clippy::too_many_arguments)]
pub fn rec_bilinear<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    src: &wgpu::Buffer,
    s: (usize, usize),
    tables: &wgpu::Buffer,
    offs: (usize, usize),
    dst: &wgpu::Buffer,
    d: (usize, usize),
) {
    let p = ImageParams {
        src_w: s.0 as u32,
        src_h: s.1 as u32,
        dst_w: d.0 as u32,
        dst_h: d.1 as u32,
        aux0: offs.0 as u32,
        aux1: offs.1 as u32,
        ..Default::default()
    };
    b.dispatch(
        &ctx.kernels.bilinear,
        &p,
        &[src, tables, dst],
        groups_1d(words8(d.0 * d.1), 256),
    );
}

#[allow(clippy::too_many_arguments)]
pub fn rec_fast<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    img: &wgpu::Buffer,
    w: usize,
    h: usize,
    scores: &wgpu::Buffer,
    threshold: u8,
    rule: CircleRule,
    border: usize,
) {
    let (kind, n) = rule.encode();
    let p = ImageParams {
        threshold: threshold as u32,
        rule_kind: kind,
        rule_n: n,
        border: border.max(3) as u32,
        ..params(w, h)
    };
    b.dispatch(
        &ctx.kernels.fast,
        &p,
        &[img, scores],
        groups_1d(words16(w * h), 256),
    );
}

#[allow(clippy::too_many_arguments)]
pub fn rec_nms<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    scores: &wgpu::Buffer,
    w: usize,
    h: usize,
    cands: &wgpu::Buffer,
    counts: &wgpu::Buffer,
    capacity: usize,
    slot: usize,
) {
    let p = ImageParams {
        capacity: capacity as u32,
        slot: slot as u32,
        ..params(w, h)
    };
    let groups = ((w as u32).div_ceil(16), (h as u32).div_ceil(16));
    b.dispatch(&ctx.kernels.nms, &p, &[scores, cands, counts], groups);
}

pub fn rec_smooth<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    img: &wgpu::Buffer,
    tmp: &wgpu::Buffer,
    out: &wgpu::Buffer,
    w: usize,
    h: usize,
) {
    let p = params(w, h);
    b.dispatch(
        &ctx.kernels.smooth_h,
        &p,
        &[img, tmp],
        groups_1d(words16(w * h), 256),
    );
    b.dispatch(
        &ctx.kernels.smooth_v,
        &p,
        &[tmp, out],
        groups_1d(words8(w * h), 256),
    );
}

/// Orientation bins of key points `first..first + count` of `kps` on a level `w` pixels wide.
#[allow(clippy::too_many_arguments)]
pub fn rec_orient<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    img: &wgpu::Buffer,
    w: usize,
    kps: &wgpu::Buffer,
    tables: &wgpu::Buffer,
    bins: &wgpu::Buffer,
    first: usize,
    count: usize,
) {
    let p = ImageParams {
        src_w: w as u32,
        aux0: first as u32,
        n_items: count as u32,
        ..Default::default()
    };
    let x = count.min(65535);
    let groups = if count == 0 {
        (0, 0)
    } else {
        (x as u32, count.div_ceil(x) as u32)
    };
    b.dispatch(&ctx.kernels.orient, &p, &[img, kps, tables, bins], groups);
}

#[allow(clippy::too_many_arguments)]
pub fn rec_describe<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    smoothed: &wgpu::Buffer,
    w: usize,
    kps: &wgpu::Buffer,
    bins: &wgpu::Buffer,
    pattern: &wgpu::Buffer,
    desc: &wgpu::Buffer,
    first: usize,
    count: usize,
) {
    let p = ImageParams {
        src_w: w as u32,
        aux0: first as u32,
        n_items: count as u32,
        ..Default::default()
    };
    b.dispatch(
        &ctx.kernels.describe,
        &p,
        &[smoothed, kps, bins, pattern, desc],
        groups_1d(8 * count, 256),
    );
}

/// Where the host's copy of a gray frame comes from ([`Gpu::gray_kept`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GrayCopy {
    /// Read back from the device.
    ReadBack,
    /// Made by the host itself (`cpu::gray::gray_of`, bit-exact with the kernel): nothing is
    /// read back.
    Host,
}

fn to_gray(w: usize, h: usize, bytes: &[u8]) -> Gray8 {
    Gray8::from_vec(w, h, bytes[..w * h].to_vec())
}

fn to_u16(n: usize, bytes: &[u8]) -> Vec<u16> {
    bytes[..2 * n]
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect()
}

/// Decodes compacted candidates (the first `n` entries) into raster order.
pub fn decode_candidates(bytes: &[u8], n: usize) -> Vec<Candidate> {
    let raw: Vec<GpuCandidate> = bytemuck::pod_collect_to_vec(&bytes[..8 * n]);
    let mut v: Vec<Candidate> = raw
        .iter()
        .map(|c| Candidate {
            score: c.score as u16,
            x: (c.xy & 0xffff) as u16,
            y: (c.xy >> 16) as u16,
        })
        .collect();
    // Atomic order is arbitrary; raster order is what the reference returns.
    v.sort_unstable_by_key(|c| (c.y, c.x));
    v
}

fn check_disk(img: &Gray8, x: usize, y: usize) -> Result<()> {
    let r = PATCH_RADIUS as usize;
    if x < r || y < r || x + r >= img.width || y + r >= img.height {
        return Err(Error::InvalidInput(format!(
            "key point ({x}, {y}) is closer than {r} px to the edge of a {}x{} level",
            img.width, img.height
        )));
    }
    Ok(())
}

/// Standalone stages, one submission each; the same results as the functions of `crate::cpu`.
impl Gpu {
    /// `cpu::gray::gray_of`.
    pub fn gray(&self, rgb: &Rgb8) -> Result<Gray8> {
        self.gray_from(rgb, None)
    }

    /// [`Gpu::gray`] reading the frame from `resident`, its [`upload_rgb`] copy, when given
    /// (a device frame: nothing is uploaded).
    pub fn gray_from(&self, rgb: &Rgb8, resident: Option<&wgpu::Buffer>) -> Result<Gray8> {
        Ok(self.gray_kept(rgb, resident, GrayCopy::ReadBack, false)?.0)
    }

    /// [`Gpu::gray_from`] with the host's copy taken as `copy` says, and with `keep` the device
    /// buffer the gray frame was written to (in the layout [`upload`] writes, so feature
    /// detection can read it in place); the caller then owns that buffer and returns it with
    /// [`Gpu::release`].
    pub fn gray_kept(
        &self,
        rgb: &Rgb8,
        resident: Option<&wgpu::Buffer>,
        copy: GrayCopy,
        keep: bool,
    ) -> Result<(Gray8, Option<wgpu::Buffer>)> {
        let (w, h) = (rgb.width, rgb.height);
        if rgb.data.len() != 3 * w * h {
            return Err(Error::InvalidInput(format!(
                "rgb image buffer holds {} bytes for {w}x{h}",
                rgb.data.len()
            )));
        }
        if w * h == 0 {
            return Ok((Gray8::new(w, h), None));
        }
        check_size(&self.ctx, w, h, 3)?;
        let ctx = &self.ctx;
        let owned = resident.is_none().then(|| upload_rgb(self, rgb));
        let src = resident.or(owned.as_ref()).expect("one of the two is set");
        let out = scratch(self, 4 * words8(w * h));
        let mut b = Batch::new(ctx);
        b.pass("gray");
        rec_gray(&mut b, ctx, src, &out, w, h);
        if copy == GrayCopy::ReadBack {
            b.read(&out, 0, (w * h) as u64);
        }
        let flight = b.start(self)?;
        // The host's own conversion runs while the device works.
        let host = (copy == GrayCopy::Host).then(|| crate::cpu::gray::gray_of(rgb));
        let (r, t) = flight.wait()?;
        let kept = keep.then(|| out.clone());
        self.release(owned.into_iter().chain((!keep).then_some(out)));
        self.add_timings(&t);
        Ok((host.unwrap_or_else(|| to_gray(w, h, &r[0])), kept))
    }

    /// `cpu::resize::halve`.
    pub fn halve(&self, img: &Gray8) -> Result<Gray8> {
        check_plane(img)?;
        let (dw, dh) = (img.width / 2, img.height / 2);
        if dw * dh == 0 {
            return Ok(Gray8::new(dw, dh));
        }
        check_size(&self.ctx, img.width, img.height, 1)?;
        let (ctx, statics) = (&self.ctx, &self.statics);
        let src = upload(self, &img.data);
        let out = scratch(self, 4 * words8(dw * dh));
        let mut b = Batch::new(ctx);
        b.pass("pyramid");
        rec_halve(
            &mut b,
            ctx,
            &statics.dummy,
            &src,
            (img.width, img.height),
            &out,
            (dw, dh),
        );
        b.read(&out, 0, (dw * dh) as u64);
        let (r, t) = b.submit(self)?;
        self.release([src, out]);
        self.add_timings(&t);
        Ok(to_gray(dw, dh, &r[0]))
    }

    /// `cpu::resize::resize_bilinear`.
    pub fn resize(&self, img: &Gray8, dw: usize, dh: usize) -> Result<Gray8> {
        check_plane(img)?;
        if dw * dh == 0 {
            return Ok(Gray8::new(dw, dh));
        }
        if img.width * img.height == 0 {
            return Err(Error::InvalidInput("cannot resample an empty image".into()));
        }
        check_size(&self.ctx, img.width, img.height, 1)?;
        check_size(&self.ctx, dw, dh, 1)?;
        let (tx, ty) = super::plan::packed_tables((img.width, img.height), (dw, dh));
        let ctx = &self.ctx;
        let tables: Vec<u32> = tx.iter().chain(&ty).copied().collect();
        let tab = upload(self, bytemuck::cast_slice(&tables));
        let src = upload(self, &img.data);
        let out = scratch(self, 4 * words8(dw * dh));
        let mut b = Batch::new(ctx);
        b.pass("pyramid");
        rec_bilinear(
            &mut b,
            ctx,
            &src,
            (img.width, img.height),
            &tab,
            (0, dw),
            &out,
            (dw, dh),
        );
        b.read(&out, 0, (dw * dh) as u64);
        let (r, t) = b.submit(self)?;
        self.release([tab, src, out]);
        self.add_timings(&t);
        Ok(to_gray(dw, dh, &r[0]))
    }

    /// `cpu::fast::score_map`.
    pub fn score_map(
        &self,
        img: &Gray8,
        threshold: u8,
        rule: CircleRule,
        border: usize,
    ) -> Result<Vec<u16>> {
        check_plane(img)?;
        let (w, h) = (img.width, img.height);
        if w * h == 0 {
            return Ok(Vec::new());
        }
        check_size(&self.ctx, w, h, 2)?;
        let ctx = &self.ctx;
        let src = upload(self, &img.data);
        let out = scratch(self, 4 * words16(w * h));
        let mut b = Batch::new(ctx);
        b.pass("fast");
        rec_fast(&mut b, ctx, &src, w, h, &out, threshold, rule, border);
        b.read(&out, 0, 2 * (w * h) as u64);
        let (r, t) = b.submit(self)?;
        self.release([src, out]);
        self.add_timings(&t);
        Ok(to_u16(w * h, &r[0]))
    }

    /// `cpu::nms::nms`, survivors in raster order. `capacity` below the survivor count exercises
    /// the overflow rule: the level is re-run with the exact count as its capacity.
    pub fn nms(
        &self,
        scores: &[u16],
        w: usize,
        h: usize,
        capacity: usize,
    ) -> Result<Vec<Candidate>> {
        if scores.len() != w * h {
            return Err(Error::InvalidInput(format!(
                "score map holds {} values for {w}x{h}",
                scores.len()
            )));
        }
        if w * h == 0 {
            return Ok(Vec::new());
        }
        check_size(&self.ctx, w, h, 2)?;
        let mut capacity = capacity.max(1);
        let src = upload(self, bytemuck::cast_slice(scores));
        loop {
            let ctx = &self.ctx;
            let cands = scratch(self, 8 * capacity);
            let counts = scratch(self, 4);
            let mut b = Batch::new(ctx);
            b.clear(&counts);
            b.pass("nms");
            rec_nms(&mut b, ctx, &src, w, h, &cands, &counts, capacity, 0);
            b.read(&counts, 0, 4);
            b.read(&cands, 0, 8 * capacity as u64);
            // On failure the buffers are dropped, not pooled: the GPU may still be using them.
            let (r, t) = b.submit(self)?;
            self.release([cands, counts]);
            self.add_timings(&t);
            let n = u32::from_le_bytes([r[0][0], r[0][1], r[0][2], r[0][3]]) as usize;
            if n > capacity {
                // The counter is exact, so one re-run with that capacity holds every survivor.
                capacity = n;
                self.count_overflow_reruns(1);
                continue;
            }
            self.release([src]);
            return Ok(decode_candidates(&r[1], n));
        }
    }

    /// `cpu::smooth::smooth`.
    pub fn smooth(&self, img: &Gray8) -> Result<Gray8> {
        check_plane(img)?;
        let (w, h) = (img.width, img.height);
        if w * h == 0 {
            return Ok(Gray8::new(w, h));
        }
        check_size(&self.ctx, w, h, 2)?;
        let ctx = &self.ctx;
        let src = upload(self, &img.data);
        let tmp = scratch(self, 4 * words16(w * h));
        let out = scratch(self, 4 * words8(w * h));
        let mut b = Batch::new(ctx);
        b.pass("smooth");
        rec_smooth(&mut b, ctx, &src, &tmp, &out, w, h);
        b.read(&out, 0, (w * h) as u64);
        let (r, t) = b.submit(self)?;
        self.release([src, tmp, out]);
        self.add_timings(&t);
        Ok(to_gray(w, h, &r[0]))
    }

    /// `cpu::orient::{moments, orientation_bin}` for each point (the disk must fit).
    pub fn orientation_bins(&self, img: &Gray8, points: &[(u16, u16)]) -> Result<Vec<u8>> {
        check_plane(img)?;
        for &(x, y) in points {
            check_disk(img, x as usize, y as usize)?;
        }
        if points.is_empty() {
            return Ok(Vec::new());
        }
        check_size(&self.ctx, img.width, img.height, 1)?;
        let packed: Vec<u32> = points
            .iter()
            .map(|&(x, y)| x as u32 | (y as u32) << 16)
            .collect();
        let (ctx, statics) = (&self.ctx, &self.statics);
        let src = upload(self, &img.data);
        let kps = upload(self, bytemuck::cast_slice(&packed));
        let bins = scratch(self, 4 * points.len());
        let mut b = Batch::new(ctx);
        b.pass("orient");
        rec_orient(
            &mut b,
            ctx,
            &src,
            img.width,
            &kps,
            &statics.orient_tables,
            &bins,
            0,
            points.len(),
        );
        b.read(&bins, 0, 4 * points.len() as u64);
        let (r, t) = b.submit(self)?;
        self.release([src, kps, bins]);
        self.add_timings(&t);
        Ok(r[0].chunks_exact(4).map(|c| c[0]).collect())
    }

    /// `cpu::describe::describe` with the standard pattern's table for each point's bin.
    pub fn describe(&self, smoothed: &Gray8, points: &[(u16, u16, u8)]) -> Result<Vec<Descriptor>> {
        check_plane(smoothed)?;
        for &(x, y, bin) in points {
            check_disk(smoothed, x as usize, y as usize)?;
            if bin as usize >= crate::cpu::orient::BINS {
                return Err(Error::InvalidInput(format!(
                    "orientation bin {bin} out of range"
                )));
            }
        }
        if points.is_empty() {
            return Ok(Vec::new());
        }
        check_size(&self.ctx, smoothed.width, smoothed.height, 1)?;
        let packed: Vec<u32> = points
            .iter()
            .map(|&(x, y, _)| x as u32 | (y as u32) << 16)
            .collect();
        let bins: Vec<u32> = points.iter().map(|&(_, _, b)| b as u32).collect();
        let n = points.len();
        let (ctx, statics) = (&self.ctx, &self.statics);
        let src = upload(self, &smoothed.data);
        let kps = upload(self, bytemuck::cast_slice(&packed));
        let bbuf = upload(self, bytemuck::cast_slice(&bins));
        let desc = scratch(self, 32 * n);
        let mut b = Batch::new(ctx);
        b.pass("describe");
        rec_describe(
            &mut b,
            ctx,
            &src,
            smoothed.width,
            &kps,
            &bbuf,
            &statics.pattern,
            &desc,
            0,
            n,
        );
        b.read(&desc, 0, 32 * n as u64);
        let (r, t) = b.submit(self)?;
        self.release([src, kps, bbuf, desc]);
        self.add_timings(&t);
        Ok(decode_descriptors(&r[0], n))
    }
}

/// Eight little-endian words per descriptor.
pub fn decode_descriptors(bytes: &[u8], n: usize) -> Vec<Descriptor> {
    let words: Vec<u32> = bytemuck::pod_collect_to_vec(&bytes[..32 * n]);
    words
        .chunks_exact(8)
        .map(|c| {
            let mut d = [0u32; 8];
            d.copy_from_slice(c);
            d
        })
        .collect()
}
