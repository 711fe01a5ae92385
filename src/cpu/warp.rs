//! Bilinear inverse warp of the thermal frame into the RGB frame (METHOD 2.7).
use crate::image::Gray8;

/// For each destination pixel (x, y), maps (x, y, 1) by `h_inv` (destination -> source, row-major,
/// f32 so that the GPU computes the same thing) and samples `src` bilinearly. Returns the warped
/// values and a validity mask (1 where the sample lies inside the source image, else 0).
pub fn warp_bilinear(
    src: &Gray8,
    h_inv: &[f32; 9],
    dst_w: usize,
    dst_h: usize,
) -> (Gray8, Vec<u8>) {
    unimplemented!()
}
