//! The Hann window xwr applies before each FFT.

/// xwr's window for an axis of `n` samples: `hanning(n + 2)[1:-1]`, the Hann window without
/// its two zero end points (so no sample is discarded), divided by its mean so the window
/// has unit gain and windowed and unwindowed spectra keep the same scale.
///
/// Computed in f64 and rounded once; xwr rounds the window to float32 before normalising,
/// which differs by at most an ulp.
pub fn hann(n: usize) -> Vec<f32> {
    // hanning(M)[i] = 0.5 - 0.5 cos(2π i / (M - 1)), M = n + 2, i = 1..=n.
    let m1 = (n + 1) as f64;
    let w: Vec<f64> = (1..=n)
        .map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / m1).cos())
        .collect();
    let mean = w.iter().sum::<f64>() / n as f64;
    w.iter().map(|v| (v / mean) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_mean_symmetric_and_positive() {
        for n in [1, 2, 3, 8, 64, 256] {
            let w = hann(n);
            let mean = w.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64;
            assert!((mean - 1.0).abs() < 1e-6, "n={n}: mean {mean}");
            for i in 0..n {
                assert!(w[i] > 0.0);
                assert!((w[i] - w[n - 1 - i]).abs() < 1e-6);
            }
        }
        // Two points: hanning(4)[1:3] = [0.75, 0.75], i.e. no weighting at all.
        assert_eq!(hann(2), vec![1.0, 1.0]);
    }

    #[test]
    fn matches_numpy_hanning() {
        // h = numpy.hanning(10)[1:-1]; h / h.mean(), printed by numpy 2.4.
        let want = [
            0.2079605, 0.73453495, 1.33333333, 1.72417122, 1.72417122, 1.33333333, 0.73453495,
            0.2079605,
        ];
        for (w, v) in hann(8).iter().zip(want) {
            assert!((f64::from(*w) - v).abs() < 1e-6, "{w} vs {v}");
        }
    }
}
