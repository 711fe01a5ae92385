//! Hamming nearest-neighbour matching of binary descriptors with a ratio test and a mutual check.
use crate::cpu::describe::Descriptor;
use rayon::prelude::*;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MatchOptions {
    /// Lowe's ratio on Hamming distances: keep when best < ratio · second best.
    pub ratio: f32,
    /// Keep only pairs that are each other's nearest neighbour.
    pub mutual: bool,
    /// Reject matches farther than this many bits (of 256).
    pub max_distance: u32,
}

impl Default for MatchOptions {
    fn default() -> Self {
        MatchOptions {
            ratio: 0.85,
            mutual: true,
            max_distance: 80,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Match {
    pub src: usize,
    pub dst: usize,
    pub distance: u32,
}

#[inline]
pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

/// (best index, best distance, second-best distance); ties keep the lower index.
fn nearest(q: &Descriptor, set: &[Descriptor]) -> Option<(usize, u32, u32)> {
    let mut best = (usize::MAX, u32::MAX, u32::MAX);
    for (i, d) in set.iter().enumerate() {
        let h = hamming(q, d);
        if h < best.1 {
            best = (i, h, best.1);
        } else if h < best.2 {
            best.2 = h;
        }
    }
    (best.0 != usize::MAX).then_some(best)
}

/// Matches `src` against `dst`, in src order.
pub fn match_descriptors(
    src: &[Descriptor],
    dst: &[Descriptor],
    opts: &MatchOptions,
) -> Vec<Match> {
    let forward: Vec<Option<(usize, u32, u32)>> = src.par_iter().map(|q| nearest(q, dst)).collect();
    let backward: Vec<usize> = if opts.mutual {
        dst.par_iter()
            .map(|q| nearest(q, src).map_or(usize::MAX, |b| b.0))
            .collect()
    } else {
        Vec::new()
    };
    forward
        .into_iter()
        .enumerate()
        .filter_map(|(i, f)| {
            let (j, d1, d2) = f?;
            if d1 > opts.max_distance {
                return None;
            }
            if d2 != u32::MAX && (d1 as f32) >= opts.ratio * d2 as f32 {
                return None;
            }
            if opts.mutual && backward[j] != i {
                return None;
            }
            Some(Match {
                src: i,
                dst: j,
                distance: d1,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desc(bits: &[usize]) -> Descriptor {
        let mut d = [0u32; 8];
        for &b in bits {
            d[b / 32] |= 1 << (b % 32);
        }
        d
    }

    #[test]
    fn hamming_counts_bits() {
        assert_eq!(hamming(&desc(&[0, 5, 255]), &desc(&[5])), 2);
    }

    #[test]
    fn ratio_and_mutual_filter() {
        let a: Vec<usize> = (0..64).collect();
        let b: Vec<usize> = (64..128).collect();
        let src = vec![desc(&a), desc(&b)];
        let mut a2 = a.clone();
        a2.push(200);
        let dst = vec![desc(&a2), desc(&b), desc(&(128..192).collect::<Vec<_>>())];
        let m = match_descriptors(&src, &dst, &MatchOptions::default());
        assert_eq!(m.len(), 2);
        assert_eq!((m[0].src, m[0].dst, m[0].distance), (0, 0, 1));
        // Ambiguous: two identical candidates fail the ratio test.
        let dst = vec![desc(&a), desc(&a)];
        let m = match_descriptors(&src[..1], &dst, &MatchOptions::default());
        assert!(m.is_empty());
    }
}
