//! Huffman coding of quantised blocks (T.81 F.1.2) into the entropy-coded segment.

use super::tables::{HuffCodes, ZIGZAG};

/// Where each zig-zag position reads its coefficient in [`super::block::quantise_block`]'s
/// transposed layout.
const ZIGZAG_T: [usize; 64] = {
    let mut t = [0usize; 64];
    let mut k = 0;
    while k < 64 {
        let n = ZIGZAG[k];
        t[k] = (n % 8) * 8 + n / 8;
        k += 1;
    }
    t
};

/// `ZIGZAG_BITS[j][b]`: the zig-zag-order bit mask of the non-zero pattern `b` of the eight
/// coefficients 8j..8j + 8 of the transposed block. Eight lookups turn a block's non-zero mask
/// into zig-zag order without reordering the coefficients themselves.
static ZIGZAG_BITS: [[u64; 256]; 8] = {
    let mut pos = [0u32; 64];
    let mut k = 0;
    while k < 64 {
        pos[ZIGZAG_T[k]] = k as u32;
        k += 1;
    }
    let mut t = [[0u64; 256]; 8];
    let mut j = 0;
    while j < 8 {
        let mut b = 0;
        while b < 256 {
            let mut m = 0u64;
            let mut i = 0;
            while i < 8 {
                if b & (1 << i) != 0 {
                    m |= 1u64 << pos[8 * j + i];
                }
                i += 1;
            }
            t[j][b] = m;
            b += 1;
        }
        j += 1;
    }
    t
};

/// Bits go into a 64-bit accumulator and leave it 32 at a time, with the 0x00 stuffed after
/// every 0xFF byte that T.81 B.1.1.5 requires.
#[derive(Clone, Copy, Default)]
pub(crate) struct BitWriter {
    acc: u64,
    n: u32,
}

impl BitWriter {
    /// Appends the low `len` bits of `bits` (len ≤ 32).
    #[inline(always)]
    fn put(&mut self, out: &mut Vec<u8>, bits: u32, len: u32) {
        // n < 32 on entry, so n + len ≤ 64: the accumulator never overflows.
        self.acc = (self.acc << len) | u64::from(bits);
        self.n += len;
        if self.n >= 32 {
            self.n -= 32;
            let word = (self.acc >> self.n) as u32;
            let bytes = word.to_be_bytes();
            let inv = !word;
            // A zero byte in !word is a 0xFF byte in word (the classic has-zero-byte test).
            if inv.wrapping_sub(0x0101_0101) & !inv & 0x8080_8080 == 0 {
                out.extend_from_slice(&bytes);
            } else {
                for b in bytes {
                    out.push(b);
                    if b == 0xff {
                        out.push(0);
                    }
                }
            }
        }
    }

    /// Pads the last byte with ones (T.81 F.1.2.3) and flushes whole bytes.
    pub fn finish(mut self, out: &mut Vec<u8>) {
        let pad = (8 - self.n % 8) % 8;
        self.acc = (self.acc << pad) | ((1u64 << pad) - 1);
        self.n += pad;
        while self.n >= 8 {
            self.n -= 8;
            let b = (self.acc >> self.n) as u8;
            out.push(b);
            if b == 0xff {
                out.push(0);
            }
        }
    }
}

/// Bit count of |v| (the "size" category of T.81 F.1.2.1) and the value's code bits: v itself
/// when positive, v − 1 (its one's complement) when negative, cut to that many bits.
#[inline(always)]
fn category(v: i32) -> (u32, u32) {
    let size = 32 - v.unsigned_abs().leading_zeros();
    let bits = (if v < 0 { v - 1 } else { v }) as u32 & ((1u32 << size) - 1);
    (size, bits)
}

/// Bit i set when coefficient i of `block` is non-zero.
#[inline(always)]
fn nonzero_bits(block: &[i16; 64]) -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SSE2 is part of x86_64: compare eight coefficients at a time with zero, pack two rows
        // of results into bytes and take their sign bits.
        let mut zero_bits = 0u64;
        // SAFETY: SSE2 is always present on x86_64; the loads read within `block`.
        unsafe {
            let z = _mm_setzero_si128();
            let p = block.as_ptr() as *const __m128i;
            for j in 0..4 {
                let a = _mm_cmpeq_epi16(_mm_loadu_si128(p.add(2 * j)), z);
                let b = _mm_cmpeq_epi16(_mm_loadu_si128(p.add(2 * j + 1)), z);
                let m = _mm_movemask_epi8(_mm_packs_epi16(a, b)) as u32 as u64;
                zero_bits |= m << (16 * j);
            }
        }
        !zero_bits
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let mut m = 0u64;
        for (i, &v) in block.iter().enumerate() {
            m |= u64::from(v != 0) << i;
        }
        m
    }
}

/// Codes one block: the DC difference from `prev_dc` (updated), then the AC run/size symbols.
#[inline(always)]
pub(crate) fn code_block(
    out: &mut Vec<u8>,
    bw: &mut BitWriter,
    block: &[i16; 64],
    prev_dc: &mut i32,
    dc: &HuffCodes,
    ac: &HuffCodes,
) {
    // The writer's state in locals for the block, so it lives in registers, not behind `bw`.
    let mut w = *bw;
    // Baseline coefficients have at most 10 bits after the DC difference (T.81 F.1.2); only
    // quality 100 on extreme blocks comes near, and the clamp keeps the stream valid there.
    let coef = |k: u32| i32::from(block[ZIGZAG_T[k as usize]]).clamp(-1023, 1023);
    let dc_now = coef(0);
    let diff = dc_now - *prev_dc;
    *prev_dc = dc_now;
    let (size, bits) = category(diff);
    let s = size as usize;
    w.put(
        out,
        (u32::from(dc.code[s]) << size) | bits,
        u32::from(dc.len[s]) + size,
    );
    // One bit per non-zero AC coefficient, in zig-zag order; the loop visits only those.
    let nz = nonzero_bits(block);
    let mut mask = 0u64;
    for (j, t) in ZIGZAG_BITS.iter().enumerate() {
        mask |= t[(nz >> (8 * j)) as usize & 0xff];
    }
    mask &= !1;
    let mut last = 0u32;
    while mask != 0 {
        let k = mask.trailing_zeros();
        mask &= mask - 1;
        let mut run = k - last - 1;
        while run >= 16 {
            // ZRL: sixteen zeros.
            w.put(out, u32::from(ac.code[0xf0]), u32::from(ac.len[0xf0]));
            run -= 16;
        }
        let (size, bits) = category(coef(k));
        let e = ac.packed[((run << 4) | size) as usize];
        w.put(out, ((e >> 8) << size) | bits, (e & 0xff) + size);
        last = k;
    }
    if last != 63 {
        // EOB: the rest of the block is zero.
        w.put(out, u32::from(ac.code[0]), u32::from(ac.len[0]));
    }
    *bw = w;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn categories_follow_t81_table_f1() {
        assert_eq!(category(0), (0, 0));
        assert_eq!(category(1), (1, 1));
        assert_eq!(category(-1), (1, 0));
        assert_eq!(category(-3), (2, 0b00));
        assert_eq!(category(3), (2, 0b11));
        assert_eq!(category(-4), (3, 0b011));
        assert_eq!(category(1023), (10, 1023));
        assert_eq!(category(-2047), (11, 0));
    }

    #[test]
    fn bytes_of_all_ones_are_stuffed_and_the_end_padded() {
        let (mut w, mut out) = (BitWriter::default(), Vec::new());
        w.put(&mut out, 0xffff_ffff, 32);
        w.put(&mut out, 0b101, 3);
        w.finish(&mut out);
        assert_eq!(out, vec![0xff, 0, 0xff, 0, 0xff, 0, 0xff, 0, 0b1011_1111]);
        let (mut w, mut out) = (BitWriter::default(), Vec::new());
        w.put(&mut out, 0x12, 8);
        w.put(&mut out, 0xff, 8);
        w.finish(&mut out);
        assert_eq!(out, vec![0x12, 0xff, 0]);
    }
}
