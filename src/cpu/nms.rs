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
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            let row = &scores[y * w..(y + 1) * w];
            row.iter().enumerate().filter_map(move |(x, &s)| {
                (s > 0 && is_local_max(scores, w, h, x, y)).then_some(Candidate {
                    score: s,
                    x: x as u16,
                    y: y as u16,
                })
            })
        })
        .collect()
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
    fn separated_peaks_both_survive() {
        let mut s = vec![0u16; 25];
        s[6] = 4;
        s[18] = 4;
        assert_eq!(nms(&s, 5, 5).len(), 2);
    }
}
