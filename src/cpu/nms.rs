//! 3×3 non-maximum suppression of a score map with a deterministic tie rule.
//!
//! A pixel with score s > 0 survives when s is strictly greater than every neighbour that comes
//! before it in raster order and at least equal to every neighbour after it. On a plateau the
//! first pixel in raster order survives, so the result never depends on evaluation order.

/// A survivor: its score and position in the level's pixel grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Candidate {
    pub score: u16,
    pub x: u16,
    pub y: u16,
}

#[inline]
pub fn is_local_max(scores: &[u16], w: usize, h: usize, x: usize, y: usize) -> bool {
    let s = scores[y * w + x];
    if s == 0 {
        return false;
    }
    for dy in -1i32..=1 {
        let yy = y as i32 + dy;
        if yy < 0 || yy >= h as i32 {
            continue;
        }
        for dx in -1i32..=1 {
            let xx = x as i32 + dx;
            if (dx == 0 && dy == 0) || xx < 0 || xx >= w as i32 {
                continue;
            }
            let q = scores[yy as usize * w + xx as usize];
            let before = dy < 0 || (dy == 0 && dx < 0);
            if q > s || (before && q == s) {
                return false;
            }
        }
    }
    true
}

/// Survivors in raster order.
pub fn nms(scores: &[u16], w: usize, h: usize) -> Vec<Candidate> {
    use rayon::prelude::*;
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let rows: Vec<Vec<Candidate>> = (0..h)
        .into_par_iter()
        .map_init(
            || vec![0u8; w],
            |keep, y| {
                let mut out = Vec::new();
                if y == 0 || y + 1 == h || w < 3 {
                    for x in 0..w {
                        if is_local_max(scores, w, h, x, y) {
                            out.push(Candidate {
                                score: scores[y * w + x],
                                x: x as u16,
                                y: y as u16,
                            });
                        }
                    }
                    return out;
                }
                interior_row(scores, w, y, keep);
                for x in [0, w - 1] {
                    keep[x] = is_local_max(scores, w, h, x, y) as u8;
                }
                let row = &scores[y * w..(y + 1) * w];
                // Survivors are sparse: read the flags eight at a time and visit only the set
                // ones (flags are 0 or 1, so a set flag's lowest bit marks its byte).
                let push = |out: &mut Vec<Candidate>, x: usize| {
                    out.push(Candidate {
                        score: row[x],
                        x: x as u16,
                        y: y as u16,
                    })
                };
                out.reserve(keep.iter().map(|&k| k as usize).sum());
                let mut words = keep.chunks_exact(8);
                for (i, word) in words.by_ref().enumerate() {
                    let mut bits = u64::from_le_bytes(word.try_into().expect("8 bytes"));
                    while bits != 0 {
                        let b = bits.trailing_zeros() as usize;
                        push(&mut out, 8 * i + b / 8);
                        bits &= bits - 1;
                    }
                }
                let tail = w - words.remainder().len();
                for (x, &k) in keep.iter().enumerate().skip(tail) {
                    if k != 0 {
                        push(&mut out, x);
                    }
                }
                out
            },
        )
        .collect();
    rows.concat()
}

crate::dispatch!(fn interior_row => interior_row_body(scores: &[u16], w: usize, y: usize, keep: &mut [u8]));

/// The tie rule of [`is_local_max`] for the pixels 1..w−1 of an interior row, as comparisons of
/// shifted slices (they vectorise).
#[inline(always)]
fn interior_row_body(scores: &[u16], w: usize, y: usize, keep: &mut [u8]) {
    let n = w - 2;
    let up = &scores[(y - 1) * w..y * w];
    let mid = &scores[y * w..(y + 1) * w];
    let down = &scores[(y + 1) * w..(y + 2) * w];
    let (ul, u, ur) = (&up[..n], &up[1..n + 1], &up[2..n + 2]);
    let (l, c, r) = (&mid[..n], &mid[1..n + 1], &mid[2..n + 2]);
    let (dl, d, dr) = (&down[..n], &down[1..n + 1], &down[2..n + 2]);
    let k = &mut keep[1..n + 1];
    for i in 0..n {
        let s = c[i];
        // Non-short-circuit `&`: no branches, so the comparisons run in vector lanes.
        let earlier = (s > ul[i]) & (s > u[i]) & (s > ur[i]) & (s > l[i]);
        let later = (s >= r[i]) & (s >= dl[i]) & (s >= d[i]) & (s >= dr[i]);
        k[i] = ((s > 0) & earlier & later) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plateau_keeps_first_in_raster_order() {
        #[rustfmt::skip]
        let s = vec![
            0, 0, 0, 0,
            0, 5, 5, 0,
            0, 5, 5, 0,
            0, 0, 0, 0,
        ];
        let c = nms(&s, 4, 4);
        assert_eq!(
            c,
            vec![Candidate {
                score: 5,
                x: 1,
                y: 1
            }]
        );
    }

    #[test]
    fn strict_maximum_wins_and_zero_never_survives() {
        #[rustfmt::skip]
        let s = vec![
            1, 2, 0,
            0, 3, 0,
            0, 0, 9,
        ];
        let c = nms(&s, 3, 3);
        assert_eq!(
            c,
            vec![Candidate {
                score: 9,
                x: 2,
                y: 2
            }]
        );
    }

    #[test]
    fn row_evaluation_equals_the_pixel_definition() {
        let mut rng = crate::rng::SplitMix64::new(9);
        for &(w, h) in &[(1, 1), (2, 5), (3, 3), (17, 33), (40, 7)] {
            // Few distinct values, so plateaus and ties are common.
            let s: Vec<u16> = (0..w * h).map(|_| (rng.next_u64() % 4) as u16).collect();
            let mut want = Vec::new();
            for y in 0..h {
                for x in 0..w {
                    if is_local_max(&s, w, h, x, y) {
                        want.push(Candidate {
                            score: s[y * w + x],
                            x: x as u16,
                            y: y as u16,
                        });
                    }
                }
            }
            assert_eq!(nms(&s, w, h), want, "{w}x{h}");
        }
    }

    #[test]
    fn separated_peaks_both_survive() {
        let mut s = vec![0u16; 25];
        s[6] = 4;
        s[18] = 4;
        assert_eq!(nms(&s, 5, 5).len(), 2);
    }
}
