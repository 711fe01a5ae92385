//! The GPU's device frame ([`crate::backend::DeviceFrame`]): an RGB frame uploaded once, in the
//! layout the kernels read ([`super::stages::upload_rgb`]), that gray conversion and composition
//! then read in place. The gray frame made from it stays on the device too, so the RGB frame's
//! feature detection reads it there ([`kept_gray`]); both go back to the buffer pool when the
//! frame is released.
use std::sync::Mutex;

use super::stages::GrayCopy;
use super::{Gpu, GpuBackend};
use crate::backend::{Composite, DeviceFrame, DeviceResident};
use crate::cpu::blend::BlendParams;
use crate::cpu::stats::OverlayStats;
use crate::image::{Gray8, Rgb8};
use crate::Result;

/// The device copy of one RGB frame.
pub struct GpuFrame {
    pub(crate) buf: wgpu::Buffer,
    pub(crate) width: usize,
    pub(crate) height: usize,
    /// The gray frame the last `gray_frame` call wrote, still on the device.
    gray: Mutex<Option<KeptGray>>,
}

/// A gray frame left on the device, with the fingerprint of the bytes read back from it: a
/// caller hands the host copy back for detection, and only that copy may use the device one.
struct KeptGray {
    buf: wgpu::Buffer,
    fingerprint: u64,
}

/// A fast 64-bit fingerprint of a gray frame's bytes (four multiply–rotate lanes over 8-byte
/// words, then the tail and the length), to tell that a host image is the one read back from a
/// kept gray frame. Not cryptographic: it guards against a caller's mix-up, not an adversary.
pub(crate) fn fingerprint(data: &[u8]) -> u64 {
    const M: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut lanes = [
        0x243f_6a88_85a3_08d3u64,
        0x1319_8a2e_0370_7344,
        0xa409_3822_299f_31d0,
        0x082e_fa98_ec4e_6c89,
    ];
    let mut chunks = data.chunks_exact(32);
    for c in &mut chunks {
        for (l, w) in lanes.iter_mut().zip(c.chunks_exact(8)) {
            let v = u64::from_le_bytes(w.try_into().expect("8 bytes"));
            *l = (*l ^ v).wrapping_mul(M).rotate_left(31);
        }
    }
    let mut h = data.len() as u64;
    for l in lanes {
        h = (h ^ l).wrapping_mul(M).rotate_left(27);
    }
    for &b in chunks.remainder() {
        h = (h ^ b as u64).wrapping_mul(M).rotate_left(7);
    }
    h ^ (h >> 29)
}

/// The device copy of `img` when `frame` kept it: `img` has the frame's size and the bytes its
/// last `gray_frame` read back. `None` otherwise (the caller uploads `img`).
pub(crate) fn kept_gray(frame: &DeviceFrame, img: &Gray8) -> Option<wgpu::Buffer> {
    let f = frame.device()?.as_any().downcast_ref::<GpuFrame>()?;
    if (f.width, f.height) != (img.width, img.height) || img.data.len() != f.width * f.height {
        return None;
    }
    let kept = f.gray.lock().ok()?;
    let k = kept.as_ref()?;
    (k.fingerprint == fingerprint(&img.data)).then(|| k.buf.clone())
}

impl DeviceResident for GpuFrame {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn into_any(self: Box<Self>) -> Box<dyn std::any::Any> {
        self
    }
}

/// The frame's GPU copy, when it has one of this size (made by a GPU backend from this frame).
fn resident<'f>(frame: &'f DeviceFrame) -> Option<&'f wgpu::Buffer> {
    let rgb = frame.rgb();
    frame
        .device()
        .and_then(|d| d.as_any().downcast_ref::<GpuFrame>())
        .filter(|f| (f.width, f.height) == (rgb.width, rgb.height))
        .map(|f| &f.buf)
}

impl GpuBackend {
    /// Whether `frame` holds `img` on the device (it is the frame's last gray frame, read back
    /// unchanged), so that [`crate::backend::Backend::features_many_on`] reads it in place.
    pub fn holds_gray(&self, frame: &DeviceFrame, img: &Gray8) -> bool {
        kept_gray(frame, img).is_some()
    }

    pub(super) fn upload_frame_impl<'a>(&self, rgb: &'a Rgb8) -> Result<DeviceFrame<'a>> {
        let (w, h) = (rgb.width, rgb.height);
        if rgb.data.len() != 3 * w * h {
            return Err(crate::Error::InvalidInput(format!(
                "rgb image buffer holds {} bytes for {w}x{h}",
                rgb.data.len()
            )));
        }
        // An empty or oversized frame stays on the host: the stages then give the answer (or
        // the error) they give for a host frame.
        if w * h == 0 || super::stages::check_size(&self.gpu.ctx, w, h, 3).is_err() {
            return Ok(DeviceFrame::host(rgb));
        }
        let buf = self.with(|g| Ok(super::stages::upload_rgb(g, rgb)))?;
        Ok(DeviceFrame::with_device(
            rgb,
            Box::new(GpuFrame {
                buf,
                width: w,
                height: h,
                gray: Mutex::new(None),
            }),
        ))
    }

    pub(super) fn gray_frame_impl(&self, frame: &DeviceFrame) -> Result<Gray8> {
        self.gray_on_frame(frame, GrayCopy::ReadBack)
    }

    /// `gray_frame_kept`: the host converts the frame, the device converts its copy and keeps
    /// it for detection; nothing is read back.
    pub(super) fn gray_frame_kept_impl(&self, frame: &DeviceFrame) -> Result<Gray8> {
        self.gray_on_frame(frame, GrayCopy::Host)
    }

    /// The gray frame of `frame`, its host copy taken as `copy` says, the device's kept in the
    /// frame with the host bytes' fingerprint. A frame without a device copy (empty or oversized)
    /// keeps nothing and takes the upload and read-back path of a host frame.
    fn gray_on_frame(&self, frame: &DeviceFrame, copy: GrayCopy) -> Result<Gray8> {
        let gpu_frame = frame
            .device()
            .and_then(|d| d.as_any().downcast_ref::<GpuFrame>());
        let keep = resident(frame).is_some() && gpu_frame.is_some();
        let copy = if keep { copy } else { GrayCopy::ReadBack };
        let (gray, kept) =
            self.with(|g: &Gpu| g.gray_kept(frame.rgb(), resident(frame), copy, keep))?;
        if let (Some(f), Some(buf)) = (gpu_frame, kept) {
            let fingerprint = fingerprint(&gray.data);
            // A gray frame kept before (a second call) may still be read by a detection in
            // flight on another thread, so it is dropped (wgpu frees it when the device is done
            // with it), never handed back to the pool. A poisoned slot keeps nothing: detection
            // then uploads the frame.
            if let Ok(mut slot) = f.gray.lock() {
                drop(slot.replace(KeptGray { buf, fingerprint }));
            }
        }
        Ok(gray)
    }

    pub(super) fn compose_frame_impl(
        &self,
        thermal: &Gray8,
        frame: &DeviceFrame,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite> {
        self.with(|g| g.compose_from(thermal, frame.rgb(), resident(frame), h_inv, lut, weights))
    }

    pub(super) fn release_frame_impl(&self, mut frame: DeviceFrame) {
        if let Some(d) = frame.take_device() {
            if let Ok(f) = d.into_any().downcast::<GpuFrame>() {
                let GpuFrame { buf, gray, .. } = *f;
                let gray = gray.into_inner().ok().flatten().map(|k| k.buf);
                self.gpu.release(std::iter::once(buf).chain(gray));
            }
        }
    }
}
