//! CPU reference of every per-pixel stage. Each module has the same name and buffer signature as
//! the GPU stage that must reproduce it (`shaders/<stage>.wgsl`).

pub mod blend;
#[cfg(target_arch = "x86_64")]
mod blend_simd;
pub mod describe;
pub mod fast;
#[cfg(target_arch = "x86_64")]
mod fast_simd;
pub mod gray;
pub mod nms;
pub mod orient;
pub mod overlay;
pub mod resize;
pub mod simd;
pub mod smooth;
pub mod warp;
#[cfg(target_arch = "x86_64")]
mod warp_simd;
