//! Warp, palette + overlay statistics and blend on the GPU (the `compose` half of the backend).
//!
//! Submission 1: upload thermal, RGB and the palette's luma table; warp (values + mask), then the
//! statistics kernel's per-workgroup partial sums, which are all that is read back. The host adds
//! them in u64 (exactly `compose::weights::overlay_sums`), turns them into `OverlayStats` and asks
//! the caller's `weights` for the blend parameters. Submission 2: blend with host-built term
//! tables; read back the composite (3·w·h bytes from a plain buffer, so no row padding).
use super::batch::{groups_1d, Batch};
use super::context::Context;
use super::params::ComposeParams;
use super::stages::{check_size, scratch, upload, upload_rgb, words8};
use super::Gpu;
use crate::backend::{Backend, Composite};
use crate::compose::weights::OverlaySums;
use crate::compose::OverlayStats;
use crate::cpu::blend::BlendParams;
use crate::image::{Gray8, Rgb8};
use crate::{Error, Result};

/// The reference's per-value terms (src/cpu/blend.rs `Terms`) in the layout blend.wgsl reads:
/// a[t][c] = α·(lut[t][c] − offset_w) at 4t + c, b[v] = β·(v − offset_2) at 1024 + v.
pub fn blend_terms(lut: &[[u8; 3]; 256], p: &BlendParams) -> Vec<f32> {
    let mut t = vec![0f32; 1024 + 256];
    for (i, c) in lut.iter().enumerate() {
        for (ch, &cw) in c.iter().enumerate() {
            t[4 * i + ch] = p.alpha * (cw as f32 - p.offset_w);
        }
    }
    for v in 0..256 {
        t[1024 + v] = p.beta * (v as f32 - p.offset_2);
    }
    t
}

fn compose_params(h: &[f32; 9], src: (usize, usize), dst: (usize, usize)) -> ComposeParams {
    ComposeParams {
        h: *h,
        src_w: src.0 as u32,
        src_h: src.1 as u32,
        dst_w: dst.0 as u32,
        dst_h: dst.1 as u32,
        ..Default::default()
    }
}

fn rec_warp<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    p: &ComposeParams,
    src: &wgpu::Buffer,
    warped: &wgpu::Buffer,
    mask: &wgpu::Buffer,
) {
    let n = (p.dst_w * p.dst_h) as usize;
    b.dispatch(
        &ctx.kernels.warp,
        p,
        &[src, warped, mask],
        groups_1d(words8(n), 256),
    );
}

/// Groups the stats kernel runs as, and so the number of partial sums it writes.
fn stats_groups(n: usize) -> (u32, u32) {
    groups_1d(words8(n), 256)
}

#[allow(clippy::too_many_arguments)]
fn rec_stats<'a>(
    b: &mut Batch<'a>,
    ctx: &'a Context,
    p: &ComposeParams,
    warped: &wgpu::Buffer,
    mask: &wgpu::Buffer,
    rgb: &wgpu::Buffer,
    lut_luma: &wgpu::Buffer,
    partials: &wgpu::Buffer,
) {
    let n = (p.dst_w * p.dst_h) as usize;
    b.dispatch(
        &ctx.kernels.stats,
        p,
        &[warped, mask, rgb, lut_luma, partials],
        stats_groups(n),
    );
}

fn sum_partials(bytes: &[u8]) -> OverlaySums {
    let w: Vec<u32> = bytemuck::pod_collect_to_vec(bytes);
    let mut s = OverlaySums::default();
    for c in w.chunks_exact(5) {
        s.count += c[0] as u64;
        s.sum_warped += c[1] as u64;
        s.sum_sq_warped += c[2] as u64;
        s.sum_rgb += c[3] as u64;
        s.sum_sq_rgb += c[4] as u64;
    }
    s
}

fn lut_luma(lut: &[[u8; 3]; 256]) -> Vec<u32> {
    lut.iter()
        .map(|c| crate::cpu::gray::luma(c[0], c[1], c[2]) as u32)
        .collect()
}

fn check_rgb(rgb: &Rgb8) -> Result<()> {
    if rgb.data.len() != 3 * rgb.width * rgb.height {
        return Err(Error::InvalidInput(format!(
            "rgb image buffer holds {} bytes for {}x{}",
            rgb.data.len(),
            rgb.width,
            rgb.height
        )));
    }
    Ok(())
}

fn check_gray(g: &Gray8) -> Result<()> {
    if g.data.len() != g.width * g.height {
        return Err(Error::InvalidInput(format!(
            "gray image buffer holds {} bytes for {}x{}",
            g.data.len(),
            g.width,
            g.height
        )));
    }
    Ok(())
}

impl Gpu {
    /// `cpu::warp::warp_bilinear`: values and mask (within the float tolerance of DESIGN §2).
    pub fn warp(
        &self,
        src: &Gray8,
        h_inv: &[f32; 9],
        dw: usize,
        dh: usize,
    ) -> Result<(Gray8, Vec<u8>)> {
        check_gray(src)?;
        if dw * dh == 0 || src.is_empty() || !h_inv.iter().all(|v| v.is_finite()) {
            // Degenerate or non-finite input: the reference's own answer (see compose()).
            return Ok(crate::cpu::warp::warp_bilinear(src, h_inv, dw, dh));
        }
        check_size(&self.ctx, src.width, src.height, 1)?;
        check_size(&self.ctx, dw, dh, 1)?;
        let ctx = &self.ctx;
        let p = compose_params(h_inv, (src.width, src.height), (dw, dh));
        let s = upload(self, &src.data);
        let warped = scratch(self, 4 * words8(dw * dh));
        let mask = scratch(self, 4 * words8(dw * dh));
        let mut b = Batch::new(ctx);
        b.pass("warp");
        rec_warp(&mut b, ctx, &p, &s, &warped, &mask);
        b.read(&warped, 0, (dw * dh) as u64);
        b.read(&mask, 0, (dw * dh) as u64);
        let (r, t) = b.submit(self)?;
        self.release([s, warped, mask]);
        self.add_timings(&t);
        Ok((Gray8::from_vec(dw, dh, r[0].clone()), r[1].clone()))
    }

    /// `compose::weights::overlay_sums` of given warped values and mask (bit-exact).
    pub fn overlay_sums(
        &self,
        warped: &Gray8,
        valid: &[u8],
        rgb: &Rgb8,
        lut: &[[u8; 3]; 256],
    ) -> Result<OverlaySums> {
        check_gray(warped)?;
        check_rgb(rgb)?;
        if (warped.width, warped.height) != (rgb.width, rgb.height)
            || valid.len() != warped.data.len()
        {
            return Err(Error::InvalidInput(
                "overlay_sums: warped, mask and rgb differ in size".into(),
            ));
        }
        let (w, h) = (rgb.width, rgb.height);
        if w * h == 0 {
            return Ok(OverlaySums::default());
        }
        check_size(&self.ctx, w, h, 3)?;
        let ctx = &self.ctx;
        let p = compose_params(&[0.0; 9], (0, 0), (w, h));
        let wb = upload(self, &warped.data);
        let mb = upload(self, valid);
        let rb = upload_rgb(self, rgb);
        let lb = upload(self, bytemuck::cast_slice(&lut_luma(lut)));
        let g = stats_groups(w * h);
        let parts = (g.0 * g.1) as usize * 5;
        let pb = scratch(self, 4 * parts);
        let mut b = Batch::new(ctx);
        b.pass("stats");
        rec_stats(&mut b, ctx, &p, &wb, &mb, &rb, &lb, &pb);
        b.read(&pb, 0, 4 * parts as u64);
        let (r, t) = b.submit(self)?;
        self.release([wb, mb, rb, lb, pb]);
        self.add_timings(&t);
        Ok(sum_partials(&r[0]))
    }

    /// `cpu::blend::blend` (bit-exact given the same warped values and mask).
    pub fn blend(
        &self,
        warped: &Gray8,
        valid: &[u8],
        rgb: &Rgb8,
        lut: &[[u8; 3]; 256],
        bp: &BlendParams,
    ) -> Result<Rgb8> {
        check_gray(warped)?;
        check_rgb(rgb)?;
        if (warped.width, warped.height) != (rgb.width, rgb.height)
            || valid.len() != warped.data.len()
        {
            return Err(Error::InvalidInput(
                "blend: warped, mask and rgb differ in size".into(),
            ));
        }
        let (w, h) = (rgb.width, rgb.height);
        if w * h == 0 {
            return Ok(rgb.clone());
        }
        check_size(&self.ctx, w, h, 3)?;
        let ctx = &self.ctx;
        let p = ComposeParams {
            gamma: bp.gamma,
            ..compose_params(&[0.0; 9], (0, 0), (w, h))
        };
        let wb = upload(self, &warped.data);
        let mb = upload(self, valid);
        let rb = upload_rgb(self, rgb);
        let tb = upload(self, bytemuck::cast_slice(&blend_terms(lut, bp)));
        let ob = scratch(self, 12 * words8(w * h));
        let mut b = Batch::new(ctx);
        b.pass("blend");
        b.dispatch(
            &ctx.kernels.blend,
            &p,
            &[&wb, &mb, &rb, &tb, &ob],
            groups_1d(words8(w * h), 256),
        );
        b.read(&ob, 0, 3 * (w * h) as u64);
        let (r, t) = b.submit(self)?;
        self.release([wb, mb, rb, tb, ob]);
        self.add_timings(&t);
        Ok(Rgb8::from_vec(w, h, r[0].clone()))
    }

    /// The whole compose stage: warp, statistics, weights (host), blend.
    pub fn compose(
        &self,
        thermal: &Gray8,
        rgb: &Rgb8,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite> {
        self.compose_from(thermal, rgb, None, h_inv, lut, weights)
    }

    /// [`Gpu::compose`] reading the RGB frame from `resident`, its [`upload_rgb`] copy, when
    /// given (a device frame: only the thermal frame and the tables are uploaded).
    pub fn compose_from(
        &self,
        thermal: &Gray8,
        rgb: &Rgb8,
        resident: Option<&wgpu::Buffer>,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite> {
        check_gray(thermal)?;
        check_rgb(rgb)?;
        let (w, h) = (rgb.width, rgb.height);
        if w * h == 0 || thermal.is_empty() || !h_inv.iter().all(|v| v.is_finite()) {
            // Nothing to warp, or a homography whose NaN/infinity handling WGSL leaves
            // unspecified: the reference gives the defined answer, at no real cost.
            return crate::backend::CpuBackend.compose(thermal, rgb, h_inv, lut, weights);
        }
        check_size(&self.ctx, thermal.width, thermal.height, 1)?;
        check_size(&self.ctx, w, h, 3)?;
        let n = w * h;
        let ctx = &self.ctx;
        let p = compose_params(h_inv, (thermal.width, thermal.height), (w, h));
        let sb = upload(self, &thermal.data);
        let owned = resident.is_none().then(|| upload_rgb(self, rgb));
        let rb = resident.or(owned.as_ref()).expect("one of the two is set");
        let lb = upload(self, bytemuck::cast_slice(&lut_luma(lut)));
        let wb = scratch(self, 4 * words8(n));
        let mb = scratch(self, 4 * words8(n));
        let g = stats_groups(n);
        let parts = (g.0 * g.1) as usize * 5;
        let pb = scratch(self, 4 * parts);
        let mut b = Batch::new(ctx);
        b.pass("warp");
        rec_warp(&mut b, ctx, &p, &sb, &wb, &mb);
        b.pass("stats");
        rec_stats(&mut b, ctx, &p, &wb, &mb, rb, &lb, &pb);
        b.read(&pb, 0, 4 * parts as u64);
        let (r, mut timings) = b.submit(self)?;
        let stats = sum_partials(&r[0]).stats();
        let bp = weights(&stats)?;
        let tb = upload(self, bytemuck::cast_slice(&blend_terms(lut, &bp)));
        let ob = scratch(self, 12 * words8(n));
        let p2 = ComposeParams {
            gamma: bp.gamma,
            ..p
        };
        let mut b = Batch::new(ctx);
        b.pass("blend");
        b.dispatch(
            &ctx.kernels.blend,
            &p2,
            &[&wb, &mb, rb, &tb, &ob],
            groups_1d(words8(n), 256),
        );
        b.read(&ob, 0, 3 * n as u64);
        let (r2, t2) = b.submit(self)?;
        timings.extend(t2);
        let image = Rgb8::from_vec(w, h, r2[0].clone());
        self.release([sb, lb, wb, mb, pb, tb, ob].into_iter().chain(owned));
        self.add_timings(&timings);
        Ok(Composite {
            image,
            stats,
            params: bp,
            warped: None,
        })
    }
}
