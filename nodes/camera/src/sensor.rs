//! The image sensor: auto-exposure, Poisson–Gaussian noise, blooming and clipping, sRGB.
//!
//! - Auto-exposure meters the frame's geometric-mean luminance (robust to lamps in view)
//!   to mid-grey, first by exposure time, then by analogue gain up to 16×; beyond that the
//!   image stays dark. More gain means fewer photo-electrons per grey level: noisier images
//!   in the dark and behind dense smoke, as real cameras give.
//! - Noise: shot noise on the photo-electrons (Gaussian with variance n, accurate above a
//!   few electrons) plus read noise, on a 4000 e⁻ full well. The unit normal deviates are
//!   Irwin–Hall sums of four uniforms cut from one 64-bit draw (within ±3.5 σ, their tails
//!   end there): a third of a ziggurat draw's cost, for 200 000 deviates a frame.
//! - Charge above full well spills into the pixels above and below (blooming), then
//!   everything is clipped and sRGB-encoded.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

const FULL_WELL_E: f32 = 4000.0;
const READ_NOISE_E: f32 = 4.0;
/// Exposure (signal per unit radiance) the longest exposure time reaches at unit gain.
const MAX_TIME_EXPOSURE: f32 = 3.0;
const MAX_GAIN: f32 = 16.0;
const MID_GREY: f32 = 0.18;
/// Share of the excess charge a saturated pixel spills 1, 2 and 3 rows away (each side).
const BLOOM: [f32; 3] = [0.3, 0.15, 0.07];

/// How the sensor exposed a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    /// Signal per unit radiance from the exposure time.
    pub time: f32,
    /// Analogue gain, 1–16.
    pub gain: f32,
}

/// Meter `radiance` (linear RGB, `[n, 3]`) as auto-exposure does.
pub fn meter(radiance: &[f32]) -> Exposure {
    let n = radiance.len() / 3;
    let log_mean = radiance
        .chunks_exact(3)
        .map(|c| (0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2] + 1e-4).ln() as f64)
        .sum::<f64>()
        / n.max(1) as f64;
    let wanted = MID_GREY / (log_mean.exp() as f32);
    let time = wanted.min(MAX_TIME_EXPOSURE);
    Exposure {
        time,
        gain: (wanted / time).clamp(1.0, MAX_GAIN),
    }
}

/// The sRGB bytes `[height, width, 3]` the sensor reads out for `radiance`, exposed with
/// `exposure`, with noise drawn from `seed`.
pub fn read_out(
    radiance: &[f32],
    width: usize,
    height: usize,
    exposure: Exposure,
    seed: u64,
) -> Vec<u8> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let per_electron = exposure.gain / FULL_WELL_E;
    let mut signal: Vec<f32> = radiance
        .iter()
        .map(|&l| {
            let electrons = (l * exposure.time * FULL_WELL_E).max(0.0);
            let noise = unit_normal(rng.random());
            (electrons + noise * (electrons + READ_NOISE_E * READ_NOISE_E).sqrt()) * per_electron
        })
        .collect();
    bloom(&mut signal, width, height);
    signal.iter().map(|&s| to_srgb(s)).collect()
}

/// A near-normal deviate (mean 0, variance 1) from 64 random bits: the Irwin–Hall sum of
/// four 16-bit uniforms, centred and scaled.
fn unit_normal(bits: u64) -> f32 {
    let sum: u32 = (0..4).map(|k| ((bits >> (16 * k)) & 0xFFFF) as u32).sum();
    // Four U(0, 1) sum to mean 2, variance 1/3.
    (sum as f32 / 65535.0 - 2.0) * 3f32.sqrt()
}

/// Spill charge above full scale along the column, as an overexposed CCD/CMOS well does.
fn bloom(signal: &mut [f32], width: usize, height: usize) {
    let excess: Vec<(usize, f32)> = signal
        .iter()
        .enumerate()
        .filter(|(_, s)| **s > 1.0)
        .map(|(i, s)| (i, s - 1.0))
        .collect();
    let row = width * 3;
    for (i, e) in excess {
        let v = i / row;
        for (k, share) in BLOOM.iter().enumerate() {
            let dv = k + 1;
            if v >= dv {
                signal[i - dv * row] += e * share;
            }
            if v + dv < height {
                signal[i + dv * row] += e * share;
            }
        }
    }
}

/// Linear → sRGB encoding through a 4096-entry table (a powf per channel costs more than
/// the ray cast); clips to [0, 1].
pub fn to_srgb(x: f32) -> u8 {
    static LUT: std::sync::OnceLock<[u8; 4096]> = std::sync::OnceLock::new();
    let lut = LUT.get_or_init(|| {
        std::array::from_fn(|i| {
            let x = i as f32 / 4095.0;
            let s = if x <= 0.003_130_8 {
                12.92 * x
            } else {
                1.055 * x.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0 + 0.5) as u8
        })
    });
    lut[(x.clamp(0.0, 1.0) * 4095.0 + 0.5) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(level: f32) -> Vec<f32> {
        vec![level; 64 * 32 * 3]
    }

    fn spread(img: &[u8]) -> f64 {
        let m = img.iter().map(|&x| x as f64).sum::<f64>() / img.len() as f64;
        (img.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / img.len() as f64).sqrt()
    }

    #[test]
    fn auto_exposure_brings_bright_and_dim_scenes_to_mid_grey_until_the_gain_runs_out() {
        for level in [0.5, 0.06, 0.02] {
            let img = read_out(&grey(level), 64, 32, meter(&grey(level)), 1);
            let mean = img.iter().map(|&x| x as f64).sum::<f64>() / img.len() as f64;
            assert!((mean - 118.0).abs() < 6.0, "{level}: {mean}");
        }
        let dark = grey(1e-4);
        let e = meter(&dark);
        assert_eq!(e.gain, MAX_GAIN);
        let img = read_out(&dark, 64, 32, e, 1);
        assert!(img.iter().map(|&x| x as f64).sum::<f64>() / (img.len() as f64) < 40.0);
    }

    #[test]
    fn dim_scenes_are_noisier_than_bright_ones() {
        let bright = read_out(&grey(0.5), 64, 32, meter(&grey(0.5)), 2);
        let dim = read_out(&grey(0.01), 64, 32, meter(&grey(0.01)), 2);
        assert!(
            spread(&dim) > 2.0 * spread(&bright),
            "{} vs {}",
            spread(&dim),
            spread(&bright)
        );
        assert_eq!(bright, read_out(&grey(0.5), 64, 32, meter(&grey(0.5)), 2));
    }

    #[test]
    fn the_noise_deviates_have_unit_variance_and_no_bias() {
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let x: Vec<f64> = (0..200_000)
            .map(|_| unit_normal(rng.random()) as f64)
            .collect();
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01,
            "{mean} {var}"
        );
    }

    #[test]
    fn a_saturated_pixel_blooms_into_its_column_only() {
        let mut scene = grey(0.01);
        let (w, v, u) = (64, 16, 20);
        for c in 0..3 {
            scene[(v * w + u) * 3 + c] = 500.0;
        }
        let exposure = Exposure {
            time: 3.0,
            gain: 1.0,
        };
        let img = read_out(&scene, w, 32, exposure, 3);
        let at = |v: usize, u: usize| img[(v * w + u) * 3];
        assert_eq!(at(v, u), 255);
        assert_eq!(at(v - 2, u), 255, "two rows up is flooded");
        assert!(at(v, u + 2) < 60, "the row beside is not");
    }
}
