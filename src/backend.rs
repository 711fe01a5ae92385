//! The per-pixel stages behind one interface, so the pipeline never knows which backend ran them.
use crate::cpu::blend::BlendParams;
use crate::cpu::dense_field::check_dense_fields;
use crate::cpu::dense_field::{DstField, Field};
use crate::cpu::dense_terms::{Eval, Frame, Sums};
use crate::cpu::stats::OverlayStats;
use crate::features::{DetectorOptions, Features};
use crate::image::{Gray8, Rgb8};
use crate::Result;

crate::named_enum! {
    /// The backend that ran (the report's `backend.kind`).
    pub enum BackendKind: clap {
        Gpu = "gpu",
        Cpu = "cpu",
    }
}

crate::named_enum! {
    /// What the user asked for: `auto` takes a hardware GPU when there is one, else the CPU.
    #[derive(Default)]
    pub enum BackendChoice: clap {
        #[default]
        Auto = "auto",
        Gpu = "gpu",
        Cpu = "cpu",
    }
}

impl std::str::FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        BackendChoice::ALL
            .iter()
            .copied()
            .find(|b| b.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown backend '{s}': use auto, gpu or cpu"))
    }
}

/// The composite and the statistics its weights were chosen from.
pub struct Composite {
    pub image: Rgb8,
    pub stats: OverlayStats,
    pub params: BlendParams,
    /// The warped thermal frame and its mask when the backend made them on the host (the CPU
    /// backend; exactly `cpu::warp::warp_bilinear`'s), so the fusion metrics reuse them instead
    /// of warping again. None from a GPU, whose copy stays on the device.
    pub warped: Option<(Gray8, Vec<u8>)>,
}

/// What a backend keeps of a frame on its device (a GPU buffer); the CPU keeps nothing.
pub trait DeviceResident: Send + Sync {
    /// For the backend that made it, to find its own type again.
    fn as_any(&self) -> &dyn std::any::Any;
    /// The owned form of [`DeviceResident::as_any`], for [`Backend::release_frame`].
    fn into_any(self: Box<Self>) -> Box<dyn std::any::Any>;
}

/// An RGB frame as the backend computes on it: the host frame it was made from, plus the
/// backend's device copy when it has one ([`Backend::upload_frame`]). The device copy is made
/// once per frame, and gray conversion and composition read it; only their results come back.
/// Hand it back with [`Backend::release_frame`] so its buffer is reused (dropped, it is freed).
pub struct DeviceFrame<'a> {
    host: &'a Rgb8,
    device: Option<Box<dyn DeviceResident>>,
}

impl<'a> DeviceFrame<'a> {
    /// A frame with no device copy: what the CPU backend (and the default methods) use.
    pub fn host(rgb: &'a Rgb8) -> DeviceFrame<'a> {
        DeviceFrame {
            host: rgb,
            device: None,
        }
    }

    /// A frame with the backend's device copy of `rgb`.
    pub fn with_device(rgb: &'a Rgb8, device: Box<dyn DeviceResident>) -> DeviceFrame<'a> {
        DeviceFrame {
            host: rgb,
            device: Some(device),
        }
    }

    pub fn rgb(&self) -> &'a Rgb8 {
        self.host
    }

    /// The device copy, when the backend made one.
    pub fn device(&self) -> Option<&dyn DeviceResident> {
        self.device.as_deref()
    }

    /// Takes the device copy out (for [`Backend::release_frame`]).
    pub fn take_device(&mut self) -> Option<Box<dyn DeviceResident>> {
        self.device.take()
    }
}

pub trait Backend: Send + Sync {
    fn kind(&self) -> BackendKind;
    /// The adapter's name as the report shows it.
    fn adapter(&self) -> String;
    /// RGB -> gray, the integer luma of `cpu::gray` (bit-exact on every backend).
    fn gray(&self, rgb: &Rgb8) -> Result<Gray8>;
    fn features(&self, img: &Gray8, opts: &DetectorOptions) -> Result<Features>;
    /// [`Backend::features`] of several images, each result that of its own call. A backend
    /// overlaps them where it can: the CPU runs them side by side, the GPU keeps several frames'
    /// submissions in flight from the calling thread.
    fn features_many(&self, imgs: &[&Gray8], opts: &DetectorOptions) -> Vec<Result<Features>> {
        imgs.iter().map(|img| self.features(img, opts)).collect()
    }
    /// [`Backend::features_many`] where an image may come with the device frame whose
    /// [`Backend::gray_frame`] it is: a backend that kept that gray frame on its device detects
    /// and describes it there instead of uploading it again (the GPU; the CPU has nothing to
    /// save). The same results, in the same order, as [`Backend::features_many`] of the images.
    fn features_many_on(
        &self,
        imgs: &[(&Gray8, Option<&DeviceFrame>)],
        opts: &DetectorOptions,
    ) -> Vec<Result<Features>> {
        let plain: Vec<&Gray8> = imgs.iter().map(|(img, _)| *img).collect();
        self.features_many(&plain, opts)
    }

    /// Warps `thermal` into the `rgb` frame with `h_inv` (RGB px -> thermal px), colours it with
    /// `lut`, measures the overlap, asks `weights` for the blend parameters and blends.
    fn compose(
        &self,
        thermal: &Gray8,
        rgb: &Rgb8,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite>;

    /// The frame on the backend's device, uploaded once for [`Backend::gray_frame`] and
    /// [`Backend::compose_frame`]; the CPU keeps the host frame only.
    fn upload_frame<'a>(&self, rgb: &'a Rgb8) -> Result<DeviceFrame<'a>> {
        check_rgb(rgb)?;
        Ok(DeviceFrame::host(rgb))
    }

    /// [`Backend::gray`] of a frame from [`Backend::upload_frame`]: the same bytes.
    fn gray_frame(&self, frame: &DeviceFrame) -> Result<Gray8> {
        self.gray(frame.rgb())
    }

    /// [`Backend::gray_frame`] without a read-back: the host converts its own frame (the
    /// integer luma every backend computes bit-exactly) while a backend with a device copy
    /// converts that copy and keeps the result for [`Backend::features_many_on`]. The same
    /// bytes as `gray_frame`; per pair only the composite then comes back from the device.
    fn gray_frame_kept(&self, frame: &DeviceFrame) -> Result<Gray8> {
        self.gray_frame(frame)
    }

    /// [`Backend::compose`] onto a frame from [`Backend::upload_frame`]: the same composite,
    /// statistics and parameters; only the composite is read back.
    fn compose_frame(
        &self,
        thermal: &Gray8,
        frame: &DeviceFrame,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite> {
        self.compose(thermal, frame.rgb(), h_inv, lut, weights)
    }

    /// Returns a frame's device copy to the backend for reuse.
    fn release_frame(&self, mut frame: DeviceFrame) {
        drop(frame.take_device());
    }

    /// The dense-registration sums (`dense::terms`) of several parameter vectors against one
    /// source/destination field pair, in the order of `evals`.
    fn dense_terms(
        &self,
        src: &Field,
        dst: &DstField,
        frame: &Frame,
        evals: &[Eval],
    ) -> Result<Vec<Sums>> {
        check_dense_fields(src, dst)?;
        Ok(crate::cpu::dense_terms::similarity_terms_many(
            src, dst, frame, evals,
        ))
    }

    /// Device time per stage (milliseconds, from GPU timestamp queries) accumulated since the
    /// last call, which resets it. Empty for backends or adapters without such timers.
    fn stage_timings(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
}

/// The CPU reference of every stage.
pub struct CpuBackend;

impl Backend for CpuBackend {
    fn kind(&self) -> BackendKind {
        BackendKind::Cpu
    }

    fn adapter(&self) -> String {
        format!("cpu reference ({} threads)", rayon::current_num_threads())
    }

    fn gray(&self, rgb: &Rgb8) -> Result<Gray8> {
        check_rgb(rgb)?;
        Ok(crate::cpu::gray::gray_of(rgb))
    }

    fn features(&self, img: &Gray8, opts: &DetectorOptions) -> Result<Features> {
        Ok(crate::features::detect_and_describe(img, opts))
    }

    fn features_many(&self, imgs: &[&Gray8], opts: &DetectorOptions) -> Vec<Result<Features>> {
        // An image's pyramid is partly sequential, so one image alone leaves cores idle.
        use rayon::prelude::*;
        imgs.par_iter()
            .map(|img| self.features(img, opts))
            .collect()
    }

    fn compose(
        &self,
        thermal: &Gray8,
        rgb: &Rgb8,
        h_inv: &[f32; 9],
        lut: &[[u8; 3]; 256],
        weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    ) -> Result<Composite> {
        let c = crate::cpu::overlay::compose(thermal, rgb, h_inv, lut, weights)?;
        Ok(Composite {
            image: c.image,
            stats: c.stats,
            params: c.params,
            warped: Some((c.warped, c.mask)),
        })
    }
}

/// The reference kernels index by the declared size; a short buffer is bad input, not a panic.
fn check_rgb(rgb: &Rgb8) -> Result<()> {
    if rgb.data.len() != 3 * rgb.width * rgb.height {
        return Err(crate::Error::InvalidInput(format!(
            "rgb image buffer holds {} bytes for {}x{}",
            rgb.data.len(),
            rgb.width,
            rgb.height
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::dense_terms::Photometric;

    #[test]
    fn dense_terms_rejects_buffers_of_the_wrong_size() {
        let src = Field {
            width: 4,
            height: 3,
            data: vec![0.1; 24],
        };
        let dst = DstField {
            width: 5,
            height: 2,
            data: vec![0.2; 60],
        };
        let frame = Frame {
            src_c: [1.5, 1.0],
            src_r: 2.0,
            dst_c: [2.0, 0.5],
            dst_r: 2.0,
        };
        let evals = [Eval {
            m: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            photo: Photometric {
                gain: 1.0,
                bias: [0.0; 2],
            },
            jacobian: true,
        }];
        let ok = CpuBackend
            .dense_terms(&src, &dst, &frame, &evals)
            .expect("valid");
        assert_eq!(ok.len(), 1);
        let short = Field {
            data: vec![0.1; 23],
            ..src.clone()
        };
        assert!(CpuBackend
            .dense_terms(&short, &dst, &frame, &evals)
            .is_err());
        let long = DstField {
            data: vec![0.2; 66],
            ..dst.clone()
        };
        assert!(CpuBackend.dense_terms(&src, &long, &frame, &evals).is_err());
        let overflow = DstField {
            width: usize::MAX / 2,
            height: 4,
            data: Vec::new(),
        };
        assert!(CpuBackend
            .dense_terms(&src, &overflow, &frame, &evals)
            .is_err());
    }
}
