//! The tables of a baseline JPEG: the example quantisation tables and the typical Huffman tables
//! of ITU-T T.81 (Annex K.1 and K.3), the zig-zag order, and the IJG quality scaling that every
//! common encoder uses, so `quality 92` means here what it means to libjpeg and OpenCV.

/// Natural (row-major) index of the k-th coefficient in zig-zag order (T.81 Figure A.6).
pub(crate) const ZIGZAG: [usize; 64] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20,
    13, 6, 7, 14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59,
    52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63,
];

/// Luminance quantisation table of T.81 Table K.1, row-major.
const LUMA_Q: [u16; 64] = [
    16, 11, 10, 16, 24, 40, 51, 61, 12, 12, 14, 19, 26, 58, 60, 55, 14, 13, 16, 24, 40, 57, 69, 56,
    14, 17, 22, 29, 51, 87, 80, 62, 18, 22, 37, 56, 68, 109, 103, 77, 24, 35, 55, 64, 81, 104, 113,
    92, 49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99,
];

/// Chrominance quantisation table of T.81 Table K.2, row-major.
const CHROMA_Q: [u16; 64] = [
    17, 18, 24, 47, 99, 99, 99, 99, 18, 21, 26, 66, 99, 99, 99, 99, 24, 26, 56, 99, 99, 99, 99, 99,
    47, 66, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99,
    99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99,
];

/// The quantisation table for `quality` (1–100, clamped), row-major: the IJG scaling
/// (5000/q below 50, 200 − 2q from 50), each entry in 1..=255 so the table fits 8 bits.
pub(crate) fn quant_table(chroma: bool, quality: u8) -> [u8; 64] {
    let q = u32::from(quality.clamp(1, 100));
    let scale = if q < 50 { 5000 / q } else { 200 - 2 * q };
    let base = if chroma { &CHROMA_Q } else { &LUMA_Q };
    let mut t = [0u8; 64];
    for (o, &b) in t.iter_mut().zip(base) {
        *o = ((u32::from(b) * scale + 50) / 100).clamp(1, 255) as u8;
    }
    t
}

/// A Huffman table as a JPEG file states it: code counts per length 1..=16 and the symbols.
pub(crate) struct HuffSpec {
    pub counts: [u8; 16],
    pub symbols: &'static [u8],
}

/// T.81 Table K.3: luminance DC.
pub(crate) const LUMA_DC: HuffSpec = HuffSpec {
    counts: [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0],
    symbols: &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
};

/// T.81 Table K.4: chrominance DC.
pub(crate) const CHROMA_DC: HuffSpec = HuffSpec {
    counts: [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0],
    symbols: &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
};

/// T.81 Table K.5: luminance AC.
pub(crate) const LUMA_AC: HuffSpec = HuffSpec {
    counts: [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d],
    symbols: &[
        0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61,
        0x07, 0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52,
        0xd1, 0xf0, 0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25,
        0x26, 0x27, 0x28, 0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45,
        0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64,
        0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83,
        0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99,
        0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6,
        0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3,
        0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8,
        0xe9, 0xea, 0xf1, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa,
    ],
};

/// T.81 Table K.6: chrominance AC.
pub(crate) const CHROMA_AC: HuffSpec = HuffSpec {
    counts: [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77],
    symbols: &[
        0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61,
        0x71, 0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33,
        0x52, 0xf0, 0x15, 0x62, 0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18,
        0x19, 0x1a, 0x26, 0x27, 0x28, 0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44,
        0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63,
        0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a,
        0x82, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97,
        0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4,
        0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca,
        0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7,
        0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa,
    ],
};

/// A Huffman table ready for encoding: per symbol, its code (right-aligned) and code length.
pub(crate) struct HuffCodes {
    pub code: [u16; 256],
    pub len: [u8; 256],
    /// Both in one word, `code << 8 | len`, so coding a symbol reads one entry.
    pub packed: [u32; 256],
}

impl HuffCodes {
    /// The canonical codes of `spec` (T.81 Annex C: codes of one length are consecutive, and
    /// moving to the next length doubles the next code).
    pub fn new(spec: &HuffSpec) -> Self {
        let mut out = HuffCodes {
            code: [0; 256],
            len: [0; 256],
            packed: [0; 256],
        };
        let mut code: u32 = 0;
        let mut k = 0;
        for (i, &n) in spec.counts.iter().enumerate() {
            for _ in 0..n {
                let s = usize::from(spec.symbols[k]);
                out.code[s] = code as u16;
                out.len[s] = i as u8 + 1;
                code += 1;
                k += 1;
            }
            code <<= 1;
        }
        for s in 0..256 {
            out.packed[s] = (u32::from(out.code[s]) << 8) | u32::from(out.len[s]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zigzag_is_a_permutation_walking_antidiagonals() {
        let mut seen = [false; 64];
        for (k, &n) in ZIGZAG.iter().enumerate() {
            assert!(!seen[n]);
            seen[n] = true;
            if k > 0 {
                // Each step moves to a neighbouring cell (also diagonally).
                let (r0, c0) = (ZIGZAG[k - 1] / 8, ZIGZAG[k - 1] % 8);
                let (r1, c1) = (n / 8, n % 8);
                assert!(r0.abs_diff(r1) <= 1 && c0.abs_diff(c1) <= 1, "step {k}");
            }
        }
    }

    #[test]
    fn quality_scaling_matches_the_ijg_formula() {
        // quality 50 is the table itself; 100 is all ones; 92 scales by 0.16.
        assert_eq!(quant_table(false, 50), LUMA_Q.map(|v| v as u8));
        assert_eq!(quant_table(true, 100), [1u8; 64]);
        let q92 = quant_table(false, 92);
        assert_eq!((q92[0], q92[1], q92[63]), (3, 2, 16));
        assert_eq!(quant_table(false, 1)[63], 255);
    }

    #[test]
    fn huffman_specs_are_complete_prefix_codes() {
        for spec in [&LUMA_DC, &CHROMA_DC, &LUMA_AC, &CHROMA_AC] {
            let n: usize = spec.counts.iter().map(|&c| usize::from(c)).sum();
            assert_eq!(n, spec.symbols.len());
            let codes = HuffCodes::new(spec);
            // Kraft sum below 1: no code of all ones, as T.81 requires.
            let kraft: f64 = spec
                .symbols
                .iter()
                .map(|&s| 0.5f64.powi(i32::from(codes.len[usize::from(s)])))
                .sum();
            assert!(kraft < 1.0);
            for &s in spec.symbols {
                let l = codes.len[usize::from(s)];
                assert!((1..=16).contains(&l));
                assert_ne!(u32::from(codes.code[usize::from(s)]), (1u32 << l) - 1);
            }
        }
    }
}
