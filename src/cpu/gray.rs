//! RGB -> gray with integer BT.601 weights, so every backend agrees to the bit.

/// Luma of one pixel: (77 R + 150 G + 29 B + 128) >> 8. The weights sum to 256.
#[inline]
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((77 * r as u32 + 150 * g as u32 + 29 * b as u32 + 128) >> 8) as u8
}

/// Converts interleaved RGB (`rgb.len() == 3 * out.len()`) to luma.
pub fn rgb_to_gray(rgb: &[u8], out: &mut [u8]) {
    use rayon::prelude::*;
    assert_eq!(rgb.len(), out.len() * 3);
    const CHUNK: usize = 16384;
    out.par_chunks_mut(CHUNK)
        .zip(rgb.par_chunks(CHUNK * 3))
        .for_each(|(o, p)| gray_chunk(p, o));
}

crate::dispatch!(fn gray_chunk => gray_chunk_body(rgb: &[u8], out: &mut [u8]));

#[inline(always)]
fn gray_chunk_body(rgb: &[u8], out: &mut [u8]) {
    for (o, p) in out.iter_mut().zip(rgb.chunks_exact(3)) {
        *o = luma(p[0], p[1], p[2]);
    }
}

/// Convenience wrapper over [`rgb_to_gray`].
pub fn gray_of(img: &crate::image::Rgb8) -> crate::image::Gray8 {
    let mut g = crate::image::Gray8::new(img.width, img.height);
    rgb_to_gray(&img.data, &mut g.data);
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luma_extremes_and_weights() {
        assert_eq!(luma(0, 0, 0), 0);
        assert_eq!(luma(255, 255, 255), 255);
        assert_eq!(luma(255, 0, 0), 77);
        assert_eq!(luma(0, 255, 0), 149);
        assert_eq!(luma(0, 0, 255), 29);
    }
}
