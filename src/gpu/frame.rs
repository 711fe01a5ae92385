//! The GPU's device frame ([`crate::backend::DeviceFrame`]): an RGB frame uploaded once, in the
//! layout the kernels read ([`super::stages::upload_rgb`]), that gray conversion and composition
//! then read in place; it goes back to the buffer pool when the frame is released.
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
            }),
        ))
    }

    pub(super) fn gray_frame_impl(&self, frame: &DeviceFrame) -> Result<Gray8> {
        self.with(|g: &Gpu| g.gray_from(frame.rgb(), resident(frame)))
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
                self.gpu.release([f.buf]);
            }
        }
    }
}
