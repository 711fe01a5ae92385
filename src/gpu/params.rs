//! Plain-old-data structs shared with WGSL. Keep in sync with shaders/common.wgsl: same field
//! order, all 4-byte fields, no implicit padding (bytemuck's `Pod` derive refuses padding).
use bytemuck::{Pod, Zeroable};

/// One image-stage dispatch (`ImageParams` in shaders/common.wgsl). Each stage documents which
/// fields it reads; unused ones are zero.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct ImageParams {
    pub src_w: u32,
    pub src_h: u32,
    pub dst_w: u32,
    pub dst_h: u32,
    pub aux0: u32,
    pub aux1: u32,
    pub threshold: u32,
    pub rule_kind: u32,
    pub rule_n: u32,
    pub border: u32,
    pub capacity: u32,
    pub slot: u32,
    pub n_items: u32,
    pub _pad: [u32; 3],
}

/// The compose stages (`ComposeParams` in shaders/common.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ComposeParams {
    /// Destination -> source homography, row major.
    pub h: [f32; 9],
    pub src_w: u32,
    pub src_h: u32,
    pub dst_w: u32,
    pub dst_h: u32,
    pub alpha: f32,
    pub beta: f32,
    pub offset_w: f32,
    pub offset_2: f32,
    pub gamma: f32,
    pub _pad: [u32; 2],
}

/// One dense-terms dispatch (`DenseParams` in shaders/common.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct DenseParams {
    pub src_w: u32,
    pub src_h: u32,
    pub dst_w: u32,
    pub dst_h: u32,
    /// `dense::terms::Frame`.
    pub src_c: [f32; 2],
    pub src_r: f32,
    pub dst_c: [f32; 2],
    pub dst_r: f32,
    /// Tiles per evaluation (the stride of the partial sums), and the first tile and first
    /// evaluation (of the bound evaluation buffer) this dispatch covers.
    pub tiles: u32,
    pub tile0: u32,
    pub eval0: u32,
    pub _pad: [u32; 3],
}

/// A compacted suppression survivor as shaders/nms.wgsl writes it: score, then x | y << 16.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuCandidate {
    pub score: u32,
    pub xy: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_match_the_wgsl_layout() {
        // 16 u32 fields in ImageParams, 20 in ComposeParams, 16 in DenseParams (naga's layout
        // of the same structs).
        assert_eq!(std::mem::size_of::<ImageParams>(), 64);
        assert_eq!(std::mem::size_of::<ComposeParams>(), 80);
        assert_eq!(std::mem::size_of::<DenseParams>(), 64);
        assert_eq!(std::mem::size_of::<GpuCandidate>(), 8);
    }
}
