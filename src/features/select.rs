//! Key point selection: the best K, spread over the image, in a total order.
//!
//! Order: score descending, then level ascending, then y, then x (all integers, so the order is
//! total and identical on every backend). Each level gets a share of K proportional to its area
//! (ORB's split). Within a level the image is cut into [`CELL`]-pixel cells; a first pass takes
//! candidates in order while their cell holds fewer than `ceil(2·K_level / cells)`, so strong
//! texture cannot take every slot, and a second pass fills what is left in order.
use crate::cpu::nms::Candidate;

pub const CELL: usize = 32;

/// A candidate tagged with its level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LevelCandidate {
    pub level: u8,
    pub c: Candidate,
}

/// The total order of DESIGN §2.
pub fn order_key(k: &LevelCandidate) -> (std::cmp::Reverse<u16>, u8, u16, u16) {
    (std::cmp::Reverse(k.c.score), k.level, k.c.y, k.c.x)
}

/// [`order_key`] packed into one integer (same order, cheaper to sort).
#[inline]
pub fn packed_key(k: &LevelCandidate) -> u64 {
    ((u16::MAX - k.c.score) as u64) << 48
        | (k.level as u64) << 40
        | (k.c.y as u64) << 20
        | k.c.x as u64
}

/// The inverse of [`packed_key`] (the key holds every field).
#[inline]
fn unpack_key(k: u64) -> LevelCandidate {
    LevelCandidate {
        level: (k >> 40) as u8,
        c: Candidate {
            score: u16::MAX - (k >> 48) as u16,
            y: (k >> 20) as u16,
            x: k as u16,
        },
    }
}

/// Sorts into the total order. Candidates straight from suppression are in raster order, i.e.
/// already ordered by everything after the score, so a stable counting sort on the score alone
/// gives the total order in linear time; any other input sorts its packed keys (plain u64
/// comparisons, no key recomputation per comparison).
pub fn sort_by_packed_key(cands: &mut [LevelCandidate]) {
    const SCORE_BITS: u64 = 0xffff << 48;
    let rest = |k: &LevelCandidate| packed_key(k) & !SCORE_BITS;
    let raster = cands.windows(2).all(|p| rest(&p[0]) < rest(&p[1]));
    if raster && cands.len() > 64 {
        let top = cands.iter().map(|k| k.c.score).max().unwrap_or(0) as usize;
        // starts[s]: where the first candidate of score `top − s` goes.
        let mut starts = vec![0usize; top + 2];
        for k in cands.iter() {
            starts[top - k.c.score as usize + 1] += 1;
        }
        for i in 1..starts.len() {
            starts[i] += starts[i - 1];
        }
        let mut sorted = vec![cands[0]; cands.len()];
        for k in cands.iter() {
            let slot = &mut starts[top - k.c.score as usize];
            sorted[*slot] = *k;
            *slot += 1;
        }
        cands.copy_from_slice(&sorted);
        return;
    }
    let mut keys: Vec<u64> = cands.iter().map(packed_key).collect();
    keys.sort_unstable();
    for (c, &k) in cands.iter_mut().zip(&keys) {
        *c = unpack_key(k);
    }
}

/// Per-level budgets for `total` points: proportional to level area, rounded, summing to `total`.
pub fn level_budgets(total: usize, scales: &[f64]) -> Vec<usize> {
    let weights: Vec<f64> = scales.iter().map(|s| s * s).collect();
    let sum: f64 = weights.iter().sum();
    let mut out: Vec<usize> = weights
        .iter()
        .map(|w| (total as f64 * w / sum).floor() as usize)
        .collect();
    let mut rest = total - out.iter().sum::<usize>();
    let mut i = 0;
    while rest > 0 && !out.is_empty() {
        let n = out.len();
        out[i % n] += 1;
        rest -= 1;
        i += 1;
    }
    out
}

/// Selects up to `budget` candidates of one level (`w`×`h` pixels); returns them in total order.
pub fn select_level(
    mut cands: Vec<LevelCandidate>,
    w: usize,
    h: usize,
    budget: usize,
) -> Vec<LevelCandidate> {
    sort_by_packed_key(&mut cands);
    if cands.len() <= budget {
        return cands;
    }
    let (cw, ch) = (w.div_ceil(CELL).max(1), h.div_ceil(CELL).max(1));
    let quota = budget.div_ceil(cw * ch).max(1);
    let mut per_cell = vec![0usize; cw * ch];
    let mut taken = vec![false; cands.len()];
    let mut n = 0;
    for (i, k) in cands.iter().enumerate() {
        if n == budget {
            break;
        }
        let cell = (k.c.y as usize / CELL) * cw + k.c.x as usize / CELL;
        if per_cell[cell] < quota {
            per_cell[cell] += 1;
            taken[i] = true;
            n += 1;
        }
    }
    for t in taken.iter_mut() {
        if n == budget {
            break;
        }
        if !*t {
            *t = true;
            n += 1;
        }
    }
    cands
        .into_iter()
        .zip(taken)
        .filter_map(|(k, t)| t.then_some(k))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(level: u8, score: u16, x: u16, y: u16) -> LevelCandidate {
        LevelCandidate {
            level,
            c: Candidate { score, x, y },
        }
    }

    #[test]
    fn order_is_total() {
        let mut v = vec![
            cand(0, 5, 3, 1),
            cand(0, 5, 1, 1),
            cand(1, 5, 0, 0),
            cand(0, 9, 9, 9),
            cand(0, 5, 0, 2),
        ];
        v.sort_by_key(order_key);
        assert_eq!(
            v,
            vec![
                cand(0, 9, 9, 9),
                cand(0, 5, 1, 1),
                cand(0, 5, 3, 1),
                cand(0, 5, 0, 2),
                cand(1, 5, 0, 0)
            ]
        );
    }

    #[test]
    fn packed_key_orders_like_the_tuple() {
        let mut rng = crate::rng::SplitMix64::new(3);
        let mut v: Vec<_> = (0..500)
            .map(|_| {
                cand(
                    (rng.next_u64() % 3) as u8,
                    (rng.next_u64() % 5) as u16,
                    (rng.next_u64() % 9) as u16,
                    (rng.next_u64() % 9) as u16,
                )
            })
            .collect();
        let mut w = v.clone();
        v.sort_by_key(order_key);
        w.sort_by_key(packed_key);
        assert_eq!(v, w);
    }

    #[test]
    fn both_sorts_give_the_total_order() {
        let mut rng = crate::rng::SplitMix64::new(4);
        // Raster order (as suppression returns it) with many equal scores, and shuffled input.
        let raster: Vec<_> = (0..40u16)
            .flat_map(|y| (0..30u16).map(move |x| (x, y)))
            .filter(|_| rng.next_u64() % 3 == 0)
            .map(|(x, y)| cand(2, (x * 7 + y * 3) % 11 + 1, x, y))
            .collect();
        let mut shuffled = raster.clone();
        for i in (1..shuffled.len()).rev() {
            shuffled.swap(i, rng.below(i + 1));
        }
        for input in [raster, shuffled] {
            assert!(input.len() > 64);
            let mut want = input.clone();
            want.sort_by_key(order_key);
            let mut got = input;
            sort_by_packed_key(&mut got);
            assert_eq!(got, want);
        }
    }

    #[test]
    fn budgets_sum_to_total() {
        let s: Vec<f64> = (0..8).map(|l| 1.2f64.powi(-l)).collect();
        let b = level_budgets(1000, &s);
        assert_eq!(b.iter().sum::<usize>(), 1000);
        assert!(b[0] > b[7]);
    }

    #[test]
    fn grid_spreads_points() {
        // 100 strong points crowd one cell, 10 weak ones sit elsewhere: the weak ones get slots.
        let mut v: Vec<_> = (0..100)
            .map(|i| cand(0, 1000 - i, i % 10, i / 10))
            .collect();
        v.extend((0..10).map(|i| cand(0, 10, 40 + 32 * i as u16, 200)));
        let s = select_level(v, 512, 512, 20);
        assert_eq!(s.len(), 20);
        assert_eq!(s.iter().filter(|k| k.c.score == 10).count(), 10);
    }
}
