//! Orientation by the intensity centroid (METHOD 2.3, formulas 9–10), quantised in integers.
//!
//! m10 = Σ x·I(x, y) and m01 = Σ y·I(x, y) over the disk of radius [`PATCH_RADIUS`] centred on the
//! key point (offsets x, y relative to it, y down). θ = atan2(m01, m10) is never evaluated: the
//! bin is the b in 0..[`BINS`] that maximises the integer dot product (m10, m01)·(c_b, s_b), with
//! (c_b, s_b) = round(512·(cos, sin)(2πb / BINS)); ties go to the lowest b, and m10 = m01 = 0 gives
//! bin 0. |m| < 2²¹ on this disk, so every product fits in an i32 on any backend.
use crate::image::Gray8;

pub const BINS: usize = 30;
pub const PATCH_RADIUS: i32 = 15;

/// Half-width of the disk on each row dy = −R..=R: the largest u with u² + dy² ≤ R².
pub fn disk_half_widths() -> [i32; (2 * PATCH_RADIUS + 1) as usize] {
    let mut out = [0; (2 * PATCH_RADIUS + 1) as usize];
    for (i, o) in out.iter_mut().enumerate() {
        let dy = i as i32 - PATCH_RADIUS;
        let mut u = 0;
        while (u + 1) * (u + 1) + dy * dy <= PATCH_RADIUS * PATCH_RADIUS {
            u += 1;
        }
        *o = u;
    }
    out
}

/// The disk as per-row byte weights over the 32 columns x − 15 ..= x + 16, for the AVX2 moments:
/// `dx[r][i]` is the column offset i − 15 and `dy[r][i]` the row offset r − 15 where column i of
/// row r lies in the disk, 0 elsewhere (column 31 never does).
pub struct DiskWeights {
    half: [i32; (2 * PATCH_RADIUS + 1) as usize],
    dx: [[i8; 32]; (2 * PATCH_RADIUS + 1) as usize],
    dy: [[i8; 32]; (2 * PATCH_RADIUS + 1) as usize],
}

impl DiskWeights {
    pub fn new() -> Self {
        let half = disk_half_widths();
        let mut dx = [[0i8; 32]; (2 * PATCH_RADIUS + 1) as usize];
        let mut dy = dx;
        for (r, &u) in half.iter().enumerate() {
            for i in 0..32 {
                let off = i as i32 - PATCH_RADIUS;
                if off.abs() <= u {
                    dx[r][i] = off as i8;
                    dy[r][i] = (r as i32 - PATCH_RADIUS) as i8;
                }
            }
        }
        DiskWeights { half, dx, dy }
    }

    /// [`moments`] over the standard disk: the AVX2 kernel where the CPU has it and the 32-column
    /// window fits in the image, the scalar loop otherwise (the same integers either way).
    pub fn moments(&self, img: &Gray8, x: usize, y: usize) -> (i32, i32) {
        #[cfg(target_arch = "x86_64")]
        {
            let r = PATCH_RADIUS as usize;
            let fits = x >= r && x + r + 2 <= img.width && y >= r && y + r < img.height;
            if fits && crate::cpu::simd::has_avx2() && img.data.len() == img.width * img.height {
                // SAFETY: AVX2 is present; rows y − 15 ..= y + 15 and columns x − 15 ..= x + 16
                // lie inside the image (checked above).
                return unsafe { moments_avx2(img, x, y, self) };
            }
        }
        moments(img, x, y, &self.half)
    }
}

impl Default for DiskWeights {
    fn default() -> Self {
        Self::new()
    }
}

/// Σ dx·I and Σ dy·I with byte multiply-adds: each pair of products is at most 2·255·15, so the
/// 16-bit sums cannot saturate; they are widened to i32 per row.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn moments_avx2(img: &Gray8, x: usize, y: usize, k: &DiskWeights) -> (i32, i32) {
    use std::arch::x86_64::*;
    let w = img.width;
    let r = PATCH_RADIUS as usize;
    let ones = _mm256_set1_epi16(1);
    let (mut sx, mut sy) = (_mm256_setzero_si256(), _mm256_setzero_si256());
    let base = img.data.as_ptr().add((y - r) * w + x - r);
    for row in 0..2 * r + 1 {
        let v = _mm256_loadu_si256(base.add(row * w) as *const __m256i);
        let wx = _mm256_loadu_si256(k.dx[row].as_ptr() as *const __m256i);
        let wy = _mm256_loadu_si256(k.dy[row].as_ptr() as *const __m256i);
        sx = _mm256_add_epi32(sx, _mm256_madd_epi16(_mm256_maddubs_epi16(v, wx), ones));
        sy = _mm256_add_epi32(sy, _mm256_madd_epi16(_mm256_maddubs_epi16(v, wy), ones));
    }
    let (mut lx, mut ly) = ([0i32; 8], [0i32; 8]);
    _mm256_storeu_si256(lx.as_mut_ptr() as *mut __m256i, sx);
    _mm256_storeu_si256(ly.as_mut_ptr() as *mut __m256i, sy);
    (lx.iter().sum(), ly.iter().sum())
}

/// Integer bin directions (c_b, s_b), scaled by 512.
pub fn bin_directions() -> [(i32, i32); BINS] {
    let mut out = [(0, 0); BINS];
    for (b, o) in out.iter_mut().enumerate() {
        let a = std::f64::consts::TAU * b as f64 / BINS as f64;
        *o = (
            (512.0 * a.cos()).round() as i32,
            (512.0 * a.sin()).round() as i32,
        );
    }
    out
}

/// Intensity moments (m10, m01) around (x, y); the disk must lie inside the image.
pub fn moments(img: &Gray8, x: usize, y: usize, half: &[i32]) -> (i32, i32) {
    let w = img.width as isize;
    let (mut m10, mut m01) = (0i32, 0i32);
    for (i, &u) in half.iter().enumerate() {
        let dy = i as i32 - PATCH_RADIUS;
        let row = (y as isize + dy as isize) * w + x as isize;
        let mut row_sum = 0i32;
        for dx in -u..=u {
            let v = img.data[(row + dx as isize) as usize] as i32;
            m10 += dx * v;
            row_sum += v;
        }
        m01 += dy * row_sum;
    }
    (m10, m01)
}

/// The orientation bin of a moment vector.
pub fn orientation_bin(m10: i32, m01: i32, dirs: &[(i32, i32); BINS]) -> u8 {
    let mut best = 0usize;
    let mut best_dot = i32::MIN;
    for (b, &(c, s)) in dirs.iter().enumerate() {
        let d = m10 * c + m01 * s;
        if d > best_dot {
            best_dot = d;
            best = b;
        }
    }
    best as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize, f: impl Fn(i32, i32) -> i32) -> Gray8 {
        let mut img = Gray8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                img.set(x, y, f(x as i32, y as i32).clamp(0, 255) as u8);
            }
        }
        img
    }

    #[test]
    fn disk_is_round() {
        let h = disk_half_widths();
        assert_eq!(h[15], 15);
        assert_eq!(h[0], 0);
        assert_eq!(h[30], 0);
        assert_eq!(h[15 + 9], 12); // 12² + 9² = 225
    }

    #[test]
    fn known_gradients_give_known_bins() {
        let half = disk_half_widths();
        let dirs = bin_directions();
        // Brighter to the right: θ = 0.
        let img = ramp(41, 41, |x, _| 4 * x + 20);
        let (m10, m01) = moments(&img, 20, 20, &half);
        assert!(m10 > 0 && m01 == 0);
        assert_eq!(orientation_bin(m10, m01, &dirs), 0);
        // Brighter downwards: θ = 90° = bin 7.5 -> tie between 7 (84°) and 8 (96°)? No: 90° is
        // 7.5 bins; the dot products of bins 7 and 8 are equal, so the lower bin wins.
        let img = ramp(41, 41, |_, y| 4 * y + 20);
        let (m10, m01) = moments(&img, 20, 20, &half);
        assert_eq!(orientation_bin(m10, m01, &dirs), 7);
        // Brighter to the left: θ = 180° = bin 15.
        let img = ramp(41, 41, |x, _| 200 - 4 * x);
        let (m10, m01) = moments(&img, 20, 20, &half);
        assert_eq!(orientation_bin(m10, m01, &dirs), 15);
        // Brighter up-left: θ = 225°, bin 18.75 -> 19.
        let img = ramp(41, 41, |x, y| 250 - 3 * x - 3 * y);
        let (m10, m01) = moments(&img, 20, 20, &half);
        assert_eq!(orientation_bin(m10, m01, &dirs), 19);
    }

    #[test]
    fn disk_weights_equal_the_scalar_moments() {
        let mut r = crate::rng::SplitMix64::new(31);
        let (w, h) = (50, 40);
        let img = Gray8::from_vec(w, h, (0..w * h).map(|_| r.next_u64() as u8).collect());
        let half = disk_half_widths();
        let k = DiskWeights::new();
        // Every centre whose disk fits, the kernel's window included or not.
        for y in 15..h - 15 {
            for x in 15..w - 15 {
                assert_eq!(
                    k.moments(&img, x, y),
                    moments(&img, x, y, &half),
                    "({x},{y})"
                );
            }
        }
        let bright = Gray8::from_vec(w, h, vec![255; w * h]);
        assert_eq!(k.moments(&bright, 20, 20), moments(&bright, 20, 20, &half));
    }

    #[test]
    fn flat_patch_is_bin_zero() {
        let img = Gray8::from_vec(31, 31, vec![90; 31 * 31]);
        let (m10, m01) = moments(&img, 15, 15, &disk_half_widths());
        assert_eq!((m10, m01), (0, 0));
        assert_eq!(orientation_bin(0, 0, &bin_directions()), 0);
    }

    #[test]
    fn moments_fit_in_i32_products() {
        // The largest |m10|: a half-disk of 255 on the right, 0 on the left.
        let img = ramp(31, 31, |x, _| if x > 15 { 255 } else { 0 });
        let (m10, _) = moments(&img, 15, 15, &disk_half_widths());
        assert!(m10 < 1 << 21);
        assert!((m10 as i64) * 512 * 2 < i32::MAX as i64);
    }
}
