//! The percentile bootstrap of a ratio of means over paired values: what `--paired A:B`
//! reports for every metric. It is a block bootstrap: whole blocks of pairs are resampled,
//! a block being one (building, smoke episode) of the split ([`crate::episode`]).
//! Consecutive frames of one episode are strongly correlated (same rooms, same smoke), so
//! resampling them one by one, as if independent, makes the interval too narrow; a split
//! whose blocks are single frames gets the ordinary i.i.d. bootstrap.

use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;

/// Resamples behind each interval.
pub const RESAMPLES: usize = 2000;

/// The seed of every interval, so that a table reproduces.
pub const SEED: u64 = 0;

/// A point estimate with its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// The statistic over all pairs.
    pub point: f64,
    /// The 2.5th percentile over the resamples.
    pub lo: f64,
    /// The 97.5th percentile over the resamples.
    pub hi: f64,
}

/// Σa / Σb over the pairs `(a, b)`, with the 2.5th and 97.5th percentiles of the same ratio
/// over `resamples` block resamples (drawn from `seed`): each resample draws as many blocks
/// as there are, with replacement, and takes all pairs of each. `blocks[i]` is pair i's
/// block. `None` for no pairs.
pub fn ratio_of_means<B: Ord>(
    pairs: &[(f64, f64)],
    blocks: &[B],
    resamples: usize,
    seed: u64,
) -> Option<Interval> {
    assert_eq!(pairs.len(), blocks.len(), "one block per pair");
    if pairs.is_empty() || resamples == 0 {
        return None;
    }
    // A resample's ratio needs only each block's sums.
    let mut sums: BTreeMap<&B, (f64, f64)> = BTreeMap::new();
    for (&(a, b), block) in pairs.iter().zip(blocks) {
        let s = sums.entry(block).or_default();
        *s = (s.0 + a, s.1 + b);
    }
    let sums: Vec<(f64, f64)> = sums.into_values().collect();
    let total = sums.iter().fold((0.0, 0.0), |t, s| (t.0 + s.0, t.1 + s.1));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut boot: Vec<f64> = (0..resamples)
        .map(|_| {
            let (sa, sb) = (0..sums.len()).fold((0.0, 0.0), |(sa, sb), _| {
                let s = sums[rng.random_range(0..sums.len())];
                (sa + s.0, sb + s.1)
            });
            sa / sb
        })
        .collect();
    boot.sort_by(f64::total_cmp);
    // 2.5 % of the resamples on either side.
    let tail = resamples / 40;
    Some(Interval {
        point: total.0 / total.1,
        lo: boot[tail],
        hi: boot[resamples - 1 - tail],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pair its own block: the i.i.d. bootstrap.
    fn iid(n: usize) -> Vec<usize> {
        (0..n).collect()
    }

    #[test]
    fn a_constant_ratio_has_no_spread() {
        let pairs: Vec<(f64, f64)> = (0..30)
            .map(|i| (1.5 * (1.0 + i as f64), 1.0 + i as f64))
            .collect();
        let i = ratio_of_means(&pairs, &iid(30), RESAMPLES, SEED).unwrap();
        for x in [i.point, i.lo, i.hi] {
            assert!((x - 1.5).abs() < 1e-12, "{i:?}");
        }
        assert!(ratio_of_means::<usize>(&[], &[], RESAMPLES, SEED).is_none());
    }

    /// B is 1 everywhere and A is 0 or 2 on half the pairs each: the ratio is A's mean, 1,
    /// whose sampling standard deviation over n pairs is 1/√n, so the 95 % interval is
    /// 1 ± 1.96/√n (0.902–1.098 at n = 400).
    #[test]
    fn the_interval_of_a_known_case_matches_the_normal_approximation() {
        let n = 400;
        let pairs: Vec<(f64, f64)> = (0..n)
            .map(|i| (if i % 2 == 0 { 0.0 } else { 2.0 }, 1.0))
            .collect();
        let i = ratio_of_means(&pairs, &iid(n), RESAMPLES, SEED).unwrap();
        let half = 1.96 / (n as f64).sqrt();
        assert_eq!(i.point, 1.0);
        assert!((i.lo - (1.0 - half)).abs() < 0.015, "{i:?}");
        assert!((i.hi - (1.0 + half)).abs() < 0.015, "{i:?}");
        // A quarter of the pairs doubles the width (√4 = 2).
        let quarter = ratio_of_means(&pairs[..n / 4], &iid(n / 4), RESAMPLES, SEED).unwrap();
        let ratio = (quarter.hi - quarter.lo) / (i.hi - i.lo);
        assert!((ratio - 2.0).abs() < 0.2, "{quarter:?} against {i:?}");
    }

    /// 400 pairs in 16 episodes of 25 frames, A being 0 or 2 per *episode* (every frame of
    /// an episode alike, as consecutive frames are). The frames carry only 16 independent
    /// values, so the true 95 % interval is 1 ± 1.96/√16 = 0.51–1.49. The i.i.d. bootstrap
    /// treats them as 400 and reports 1 ± 1.96/√400 (0.90–1.10), 5× too narrow; the block
    /// bootstrap finds the right width.
    #[test]
    fn correlated_blocks_widen_the_interval_to_the_known_width() {
        let (episodes, per) = (16, 25);
        let pairs: Vec<(f64, f64)> = (0..episodes * per)
            .map(|i| (if (i / per) % 2 == 0 { 0.0 } else { 2.0 }, 1.0))
            .collect();
        let blocks: Vec<usize> = (0..pairs.len()).map(|i| i / per).collect();
        let naive = ratio_of_means(&pairs, &iid(pairs.len()), RESAMPLES, SEED).unwrap();
        let block = ratio_of_means(&pairs, &blocks, RESAMPLES, SEED).unwrap();
        assert_eq!((naive.point, block.point), (1.0, 1.0));
        let width = |i: Interval| i.hi - i.lo;
        let (true_half, naive_half) = (1.96 / 4.0, 1.96 / 20.0);
        assert!((width(naive) / 2.0 - naive_half).abs() < 0.015, "{naive:?}");
        assert!(
            (width(block) / 2.0 - true_half).abs() < 0.08,
            "{block:?}: half-width should be {true_half}"
        );
        assert!(
            width(block) > 4.0 * width(naive),
            "{block:?} against {naive:?}"
        );
    }

    #[test]
    fn the_same_seed_reproduces_and_another_differs() {
        let pairs: Vec<(f64, f64)> = (0..50)
            .map(|i| ((i * 7 % 13) as f64, 5.0 + (i % 3) as f64))
            .collect();
        let a = ratio_of_means(&pairs, &iid(50), RESAMPLES, SEED).unwrap();
        assert_eq!(
            a,
            ratio_of_means(&pairs, &iid(50), RESAMPLES, SEED).unwrap()
        );
        let b = ratio_of_means(&pairs, &iid(50), RESAMPLES, SEED + 1).unwrap();
        assert_eq!(a.point, b.point);
        assert_ne!((a.lo, a.hi), (b.lo, b.hi));
    }
}
