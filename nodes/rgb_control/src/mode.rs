//! The control images, one per `mode` param, and the random draw each frame makes.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// What replaces the camera image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// All black: no scene at all.
    Blank,
    /// Every code uniform in 200–255: a saturated sensor, no scene.
    Overexposed,
    /// The clear image under strong Gaussian noise (`noise_sigma` codes), clipped. The
    /// scene is still there, buried: blank and overexposed already ask what the guidance
    /// does with no scene, this asks what it does with a corrupted one (a dark, noisy
    /// frame), and pure noise would add nothing but another scene-less image.
    Noise,
    /// Depth-independent haze at the frame's mean transmission ([`crate::haze`]).
    Haze,
}

impl Mode {
    /// The names of the `mode` param, in [`Mode::ALL`] order.
    pub const NAMES: [&str; 4] = ["blank", "overexposed", "noise", "haze"];
    /// Every mode.
    pub const ALL: [Mode; 4] = [Mode::Blank, Mode::Overexposed, Mode::Noise, Mode::Haze];

    /// The mode named `name` (one of [`Mode::NAMES`]).
    pub fn from_name(name: &str) -> Option<Mode> {
        Self::NAMES
            .iter()
            .position(|&n| n == name)
            .map(|i| Self::ALL[i])
    }

    /// Whether the mode needs the smoky image and the smoke reading as well as the clear
    /// image.
    pub fn needs_smoke(self) -> bool {
        self == Mode::Haze
    }
}

/// Frame `frame_id`'s random generator: the same frame draws the same pixels in every run.
pub fn frame_rng(seed: u64, frame_id: u64) -> rand_pcg::Pcg64 {
    rand_pcg::Pcg64::seed_from_u64(seed ^ frame_id.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// Every code uniform in 200–255 (inclusive).
pub fn overexposed_into(rng: &mut impl Rng, out: &mut [u8]) {
    for o in out {
        *o = rng.random_range(200..=255);
    }
}

/// `clear` plus Gaussian noise of `sigma` codes, rounded and clipped to 0–255.
pub fn noisy_into(clear: &[u8], sigma: f32, rng: &mut impl Rng, out: &mut [u8]) {
    let normal = Normal::new(0.0f32, sigma).expect("sigma is checked finite and positive");
    for (o, &c) in out.iter_mut().zip(clear) {
        *o = (c as f32 + normal.sample(rng)).round().clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_modes_agree() {
        for (name, mode) in Mode::NAMES.into_iter().zip(Mode::ALL) {
            assert_eq!(Mode::from_name(name), Some(mode));
        }
        assert_eq!(Mode::from_name("fog"), None);
        assert!(Mode::Haze.needs_smoke() && !Mode::Noise.needs_smoke());
    }

    #[test]
    fn overexposed_covers_200_to_255_and_noise_has_its_sigma() {
        let mut out = vec![0u8; 30_000];
        overexposed_into(&mut frame_rng(1, 2), &mut out);
        assert_eq!(out.iter().min(), Some(&200));
        assert_eq!(out.iter().max(), Some(&255));
        let clear = vec![128u8; 30_000];
        noisy_into(&clear, 40.0, &mut frame_rng(1, 2), &mut out);
        let n = out.len() as f64;
        let mean = out.iter().map(|&v| v as f64).sum::<f64>() / n;
        let sd = (out.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(
            (mean - 128.0).abs() < 1.0 && (sd - 40.0).abs() < 1.0,
            "{mean} {sd}"
        );
        // Another frame draws other noise; the same frame the same.
        let mut again = vec![0u8; 30_000];
        noisy_into(&clear, 40.0, &mut frame_rng(1, 2), &mut again);
        assert_eq!(out, again);
        noisy_into(&clear, 40.0, &mut frame_rng(1, 3), &mut again);
        assert_ne!(out, again);
    }
}
