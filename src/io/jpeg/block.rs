//! From pixels to quantised coefficients: one strip of 8 rows at a time, colour-converted to
//! planar level-shifted samples, then per 8×8 block a separable float DCT (the Arai–Agui–Nakajima
//! factorisation, whose output scale is folded into the quantiser) and rounding.
//!
//! Every step is plain element-wise `f32` arithmetic in a fixed order (no FMA: Rust never
//! contracts), written so that LLVM vectorises it over the 8 columns of a block; the AVX2 build
//! and the baseline build therefore give the same coefficients bit for bit, and so the same file.

/// BT.601 full-range RGB → YCbCr of JFIF, level-shifted by 128 (what the DCT takes).
#[inline(always)]
fn ycbcr(r: f32, g: f32, b: f32) -> (f32, f32, f32) {
    let y = 0.299 * r + 0.587 * g + 0.114 * b - 128.0;
    let cb = -0.168_735_9 * r - 0.331_264_1 * g + 0.5 * b;
    let cr = 0.5 * r - 0.418_687_6 * g - 0.081_312_4 * b;
    (y, cb, cr)
}

/// Fills `planes` (one per component, each `8 × pw` samples, `pw` = width rounded up to 8)
/// with the strip of rows `y0..y0 + 8` of the image, repeating the last row and column into the
/// padding (what decoders crop away, and the cheapest padding to code).
#[inline(always)]
pub(crate) fn fill_strip(
    data: &[u8],
    w: usize,
    h: usize,
    channels: usize,
    y0: usize,
    pw: usize,
    planes: &mut [Vec<f32>],
) {
    for r in 0..8 {
        let y = (y0 + r).min(h - 1);
        let src = &data[y * w * channels..(y + 1) * w * channels];
        let at = r * pw;
        if channels == 1 {
            let p = &mut planes[0][at..at + pw];
            for (o, &v) in p.iter_mut().zip(src) {
                *o = f32::from(v) - 128.0;
            }
            let last = p[w - 1];
            p[w..].fill(last);
        } else {
            let (a, rest) = planes.split_at_mut(1);
            let (b, c) = rest.split_at_mut(1);
            let py = &mut a[0][at..at + pw];
            let pb = &mut b[0][at..at + pw];
            let pr = &mut c[0][at..at + pw];
            for (((px, oy), ob), or) in src
                .chunks_exact(3)
                .zip(py.iter_mut())
                .zip(pb.iter_mut())
                .zip(pr.iter_mut())
            {
                let (yy, cb, cr) = ycbcr(f32::from(px[0]), f32::from(px[1]), f32::from(px[2]));
                *oy = yy;
                *ob = cb;
                *or = cr;
            }
            for p in [py, pb, pr] {
                let last = p[w - 1];
                p[w..].fill(last);
            }
        }
    }
}

type Rows = [[f32; 8]; 8];

/// One 8-point AAN DCT pass down the columns of `d` (element-wise over the 8 lanes).
#[inline(always)]
fn dct_columns(d: &Rows) -> Rows {
    let mut o = [[0f32; 8]; 8];
    for c in 0..8 {
        let tmp0 = d[0][c] + d[7][c];
        let tmp7 = d[0][c] - d[7][c];
        let tmp1 = d[1][c] + d[6][c];
        let tmp6 = d[1][c] - d[6][c];
        let tmp2 = d[2][c] + d[5][c];
        let tmp5 = d[2][c] - d[5][c];
        let tmp3 = d[3][c] + d[4][c];
        let tmp4 = d[3][c] - d[4][c];
        // Even part.
        let tmp10 = tmp0 + tmp3;
        let tmp13 = tmp0 - tmp3;
        let tmp11 = tmp1 + tmp2;
        let tmp12 = tmp1 - tmp2;
        o[0][c] = tmp10 + tmp11;
        o[4][c] = tmp10 - tmp11;
        let z1 = (tmp12 + tmp13) * 0.707_106_77;
        o[2][c] = tmp13 + z1;
        o[6][c] = tmp13 - z1;
        // Odd part.
        let tmp10 = tmp4 + tmp5;
        let tmp11 = tmp5 + tmp6;
        let tmp12 = tmp6 + tmp7;
        let z5 = (tmp10 - tmp12) * 0.382_683_43;
        let z2 = 0.541_196_1 * tmp10 + z5;
        let z4 = 1.306_563 * tmp12 + z5;
        let z3 = tmp11 * 0.707_106_77;
        let z11 = tmp7 + z3;
        let z13 = tmp7 - z3;
        o[5][c] = z13 + z2;
        o[3][c] = z13 - z2;
        o[1][c] = z11 + z4;
        o[7][c] = z11 - z4;
    }
    o
}

#[inline(always)]
fn transpose(d: &Rows) -> Rows {
    let mut t = [[0f32; 8]; 8];
    for (r, row) in d.iter().enumerate() {
        for (c, &v) in row.iter().enumerate() {
            t[c][r] = v;
        }
    }
    t
}

/// The divisors of a quantisation table as reciprocals, laid out as [`quantise_block`] reads
/// its coefficients: transposed (the second DCT pass runs on the transposed block) and with the
/// AAN output scale folded in.
pub(crate) fn reciprocals(q: &[u8; 64]) -> [f32; 64] {
    let aan = |k: usize| {
        if k == 0 {
            1.0
        } else {
            (k as f64 * std::f64::consts::PI / 16.0).cos() * std::f64::consts::SQRT_2
        }
    };
    let mut out = [0f32; 64];
    for v in 0..8 {
        for u in 0..8 {
            let d = f64::from(q[v * 8 + u]) * aan(v) * aan(u) * 8.0;
            // Transposed: the coefficient of vertical frequency v, horizontal u sits at u·8 + v.
            out[u * 8 + v] = (1.0 / d) as f32;
        }
    }
    out
}

/// Adding 1.5·2²³ rounds an f32 of magnitude below 2²² to the nearest integer, ties to even, in
/// the default rounding mode, and leaves that integer in the mantissa: the same answer in every
/// build (no libm call).
const ROUND: f32 = 12_582_912.0;

/// The quantised coefficients of the 8×8 block at column `bx` of a strip plane (`pw` wide),
/// transposed (index u·8 + v for horizontal frequency u, vertical v).
#[inline(always)]
pub(crate) fn quantise_block(plane: &[f32], pw: usize, bx: usize, recip: &[f32; 64]) -> [i16; 64] {
    let mut d = [[0f32; 8]; 8];
    for (r, row) in d.iter_mut().enumerate() {
        row.copy_from_slice(&plane[r * pw + bx * 8..r * pw + bx * 8 + 8]);
    }
    let g = dct_columns(&transpose(&dct_columns(&d)));
    let mut out = [0i16; 64];
    for r in 0..8 {
        for c in 0..8 {
            let x = g[r][c] * recip[r * 8 + c];
            // The rounded integer sits in the low mantissa bits of x + ROUND: reading it there
            // avoids a saturating float → int conversion, which LLVM would not vectorise.
            out[r * 8 + c] = ((x + ROUND).to_bits() as i32 - ROUND.to_bits() as i32) as i16;
        }
    }
    out
}
