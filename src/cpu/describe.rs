//! Steered binary descriptor (METHOD 2.4, formula 11): bit i = 1 when I(p + a_i) < I(p + b_i) on
//! the smoothed level image, with the pair pattern pre-rotated for the key point's orientation bin.
use crate::image::Gray8;

/// 256 bits as eight little-endian words: bit i lives in word i / 32, bit i % 32.
pub type Descriptor = [u32; 8];

/// One rotated test: offsets (ax, ay, bx, by) from the key point.
pub type PairOffsets = [i8; 4];

/// Descriptor of the key point at (x, y); every offset must stay inside the image.
pub fn describe(smoothed: &Gray8, x: usize, y: usize, pairs: &[PairOffsets; 256]) -> Descriptor {
    let w = smoothed.width as isize;
    let c = y as isize * w + x as isize;
    let px = |dx: i8, dy: i8| smoothed.data[(c + dy as isize * w + dx as isize) as usize];
    let mut d = [0u32; 8];
    for (i, p) in pairs.iter().enumerate() {
        if px(p[0], p[1]) < px(p[2], p[3]) {
            d[i / 32] |= 1 << (i % 32);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_follow_the_comparison() {
        // A patch brighter to the right: a test "left < right" gives 1, the reverse gives 0.
        let mut img = Gray8::new(9, 9);
        for y in 0..9 {
            for x in 0..9 {
                img.set(x, y, (x * 20) as u8);
            }
        }
        let mut pairs = [[0i8; 4]; 256];
        pairs[0] = [-2, 0, 2, 0];
        pairs[1] = [2, 0, -2, 0];
        pairs[33] = [-1, -1, 1, 1];
        pairs[255] = [0, -2, 0, 2]; // equal values: not strictly less, bit 0
        let d = describe(&img, 4, 4, &pairs);
        assert_eq!(d[0] & 0b11, 0b01);
        assert_eq!(d[1], 1 << 1);
        assert_eq!(d[7] >> 31, 0);
    }
}
