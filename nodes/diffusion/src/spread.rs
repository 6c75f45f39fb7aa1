//! What K samples of one frame say per pixel: the depth the node publishes (their median),
//! how much they disagree (their standard deviation, in metres) and a confidence in [0, 1]
//! that falls as they disagree. Where the radar gives the refiner little to go on, its
//! samples spread; where the condition pins the depth down, they agree.

/// Per-pixel median and standard deviation of `k` samples laid out one after another
/// (`samples` is `k` images of `depth.len()` pixels). The median (for even `k` the mean of
/// the middle two) keeps one stray sample from moving the published depth; the standard
/// deviation is the sample one (divisor `k − 1`), 0 for a single sample.
pub fn summarize(samples: &[f32], k: usize, depth: &mut [f32], std: &mut [f32]) {
    let pixels = depth.len();
    assert!(k >= 1 && samples.len() == k * pixels && std.len() == pixels);
    let mut values = vec![0.0f32; k];
    for p in 0..pixels {
        for (i, v) in values.iter_mut().enumerate() {
            *v = samples[i * pixels + p];
        }
        values.sort_unstable_by(f32::total_cmp);
        depth[p] = if k % 2 == 1 {
            values[k / 2]
        } else {
            0.5 * (values[k / 2 - 1] + values[k / 2])
        };
        std[p] = if k == 1 {
            0.0
        } else {
            let mean = values.iter().sum::<f32>() / k as f32;
            let ss: f32 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
            (ss / (k - 1) as f32).sqrt()
        };
    }
}

/// Confidence from a pixel's standard deviation: exp(−σ / scale), 1 where the samples agree
/// and 1/e where they disagree by `scale_m` metres.
pub fn confidence(std_m: f32, scale_m: f32) -> f32 {
    (-std_m / scale_m).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_sample_std_per_pixel() {
        // Two pixels, four samples: pixel 0 agrees, pixel 1 has one stray sample.
        let samples = [2.0, 1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 9.0];
        let (mut depth, mut std) = ([0.0; 2], [0.0; 2]);
        summarize(&samples, 4, &mut depth, &mut std);
        assert_eq!(depth, [2.0, 1.0]);
        assert_eq!(std[0], 0.0);
        // values 1, 1, 1, 9: mean 3, squares 4+4+4+36 = 48, / 3 = 16
        assert!((std[1] - 4.0).abs() < 1e-6, "{}", std[1]);
    }

    #[test]
    fn odd_k_takes_the_middle_and_one_sample_has_no_spread() {
        let (mut depth, mut std) = ([0.0; 1], [0.0; 1]);
        summarize(&[5.0, 1.0, 3.0], 3, &mut depth, &mut std);
        assert_eq!(depth, [3.0]);
        assert!((std[0] - 2.0).abs() < 1e-6);
        summarize(&[7.0], 1, &mut depth, &mut std);
        assert_eq!((depth[0], std[0]), (7.0, 0.0));
    }

    #[test]
    fn confidence_falls_with_spread() {
        assert_eq!(confidence(0.0, 0.25), 1.0);
        assert!((confidence(0.25, 0.25) - (-1.0f32).exp()).abs() < 1e-7);
        assert!(confidence(1.0, 0.25) < confidence(0.5, 0.25));
    }
}
