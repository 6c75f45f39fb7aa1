//! The percentile bootstrap of a ratio of means over paired values: what `--paired A:B`
//! reports for every metric. Pairs are resampled as independent units; frames that are
//! correlated (consecutive frames of one episode) make the interval too narrow.

use rand::{Rng, SeedableRng};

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
/// over `resamples` resamples of the pairs (drawn with replacement, from `seed`). `None`
/// for no pairs.
pub fn ratio_of_means(pairs: &[(f64, f64)], resamples: usize, seed: u64) -> Option<Interval> {
    if pairs.is_empty() || resamples == 0 {
        return None;
    }
    let ratio = |idx: &mut dyn Iterator<Item = usize>| {
        let (sa, sb) = idx.fold((0.0, 0.0), |(sa, sb), i| (sa + pairs[i].0, sb + pairs[i].1));
        sa / sb
    };
    let point = ratio(&mut (0..pairs.len()));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut boot: Vec<f64> = (0..resamples)
        .map(|_| ratio(&mut (0..pairs.len()).map(|_| rng.random_range(0..pairs.len()))))
        .collect();
    boot.sort_by(f64::total_cmp);
    // 2.5 % of the resamples on either side.
    let tail = resamples / 40;
    Some(Interval {
        point,
        lo: boot[tail],
        hi: boot[resamples - 1 - tail],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_ratio_has_no_spread() {
        let pairs: Vec<(f64, f64)> = (0..30)
            .map(|i| (1.5 * (1.0 + i as f64), 1.0 + i as f64))
            .collect();
        let i = ratio_of_means(&pairs, RESAMPLES, SEED).unwrap();
        for x in [i.point, i.lo, i.hi] {
            assert!((x - 1.5).abs() < 1e-12, "{i:?}");
        }
        assert!(ratio_of_means(&[], RESAMPLES, SEED).is_none());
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
        let i = ratio_of_means(&pairs, RESAMPLES, SEED).unwrap();
        let half = 1.96 / (n as f64).sqrt();
        assert_eq!(i.point, 1.0);
        assert!((i.lo - (1.0 - half)).abs() < 0.015, "{i:?}");
        assert!((i.hi - (1.0 + half)).abs() < 0.015, "{i:?}");
        // A quarter of the pairs doubles the width (√4 = 2).
        let quarter = ratio_of_means(&pairs[..n / 4], RESAMPLES, SEED).unwrap();
        let ratio = (quarter.hi - quarter.lo) / (i.hi - i.lo);
        assert!((ratio - 2.0).abs() < 0.2, "{quarter:?} against {i:?}");
    }

    #[test]
    fn the_same_seed_reproduces_and_another_differs() {
        let pairs: Vec<(f64, f64)> = (0..50)
            .map(|i| ((i * 7 % 13) as f64, 5.0 + (i % 3) as f64))
            .collect();
        let a = ratio_of_means(&pairs, RESAMPLES, SEED).unwrap();
        assert_eq!(a, ratio_of_means(&pairs, RESAMPLES, SEED).unwrap());
        let b = ratio_of_means(&pairs, RESAMPLES, SEED + 1).unwrap();
        assert_eq!(a.point, b.point);
        assert_ne!((a.lo, a.hi), (b.lo, b.hi));
    }
}
