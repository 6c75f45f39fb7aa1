//! Depth-independent haze at the frame's mean transmission: I = J·T̄ + A·(1 − T̄) in linear
//! light, with J the clear image and T̄ the frame's mean transmission (the split's
//! `smoke[2]`), the same T̄ at every pixel. The airlight A is per channel, chosen so the
//! haze image has the smoky image's mean: A = (mean(I_smoky) − T̄·mean(J)) / (1 − T̄),
//! clamped to [0, 1]. So the haze image matches the smoky one in overall contrast loss and
//! colour, but the veil no longer grows with distance: whatever GRADE gains from the smoky
//! image and not from this one, it gains from the smoke's depth cue.

use crate::srgb;

/// Below this distance from 1, T̄ is clear air: the airlight is undefined and irrelevant.
const CLEAR: f32 = 1e-4;

/// The per-channel airlight (linear) that gives the haze image the smoky image's mean;
/// `None` for clear air (T̄ ≈ 1). `clear` and `smoky` are interleaved RGB codes.
pub fn airlight(clear: &[u8], smoky: &[u8], transmission: f32) -> Option<[f32; 3]> {
    if transmission >= 1.0 - CLEAR {
        return None;
    }
    let mean = |img: &[u8], c: usize| {
        let px = img.len() / 3;
        img.iter()
            .skip(c)
            .step_by(3)
            .map(|&v| srgb::to_linear(v) as f64)
            .sum::<f64>()
            / px.max(1) as f64
    };
    let t = transmission as f64;
    Some(std::array::from_fn(|c| {
        ((mean(smoky, c) - t * mean(clear, c)) / (1.0 - t)).clamp(0.0, 1.0) as f32
    }))
}

/// The haze image of `clear` (interleaved RGB codes) at mean transmission `transmission`
/// (clamped to [0, 1]), whose mean matches `smoky`'s, into `out`.
pub fn haze_into(clear: &[u8], smoky: &[u8], transmission: f32, out: &mut [u8]) {
    let t = transmission.clamp(0.0, 1.0);
    let Some(a) = airlight(clear, smoky, t) else {
        out.copy_from_slice(clear);
        return;
    };
    for (i, (o, &j)) in out.iter_mut().zip(clear).enumerate() {
        *o = srgb::from_linear(srgb::to_linear(j) * t + a[i % 3] * (1.0 - t));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic scene: a near half and a far half, and its "smoky" image with a
    /// depth-dependent veil (the far half veiled more).
    fn scene() -> (Vec<u8>, Vec<u8>, f32) {
        let px = 64;
        let mut clear = Vec::new();
        let mut smoky = Vec::new();
        let airlight = [0.8f32, 0.7, 0.6];
        let mut transmissions = Vec::new();
        for p in 0..px {
            let t = if p < px / 2 { 0.8 } else { 0.3 };
            transmissions.push(t);
            for (c, a) in airlight.iter().enumerate() {
                let j = srgb::to_linear((40 + 3 * p + 20 * c) as u8);
                clear.push(srgb::from_linear(j));
                smoky.push(srgb::from_linear(j * t + a * (1.0 - t)));
            }
        }
        let mean_t = transmissions.iter().sum::<f32>() / px as f32;
        (clear, smoky, mean_t)
    }

    fn channel_means(img: &[u8]) -> [f64; 3] {
        std::array::from_fn(|c| {
            img.iter()
                .skip(c)
                .step_by(3)
                .map(|&v| srgb::to_linear(v) as f64)
                .sum::<f64>()
                / (img.len() / 3) as f64
        })
    }

    #[test]
    fn the_haze_image_has_the_smoky_mean_and_one_transmission_everywhere() {
        let (clear, smoky, t) = scene();
        let mut haze = vec![0; clear.len()];
        haze_into(&clear, &smoky, t, &mut haze);
        let (h, s) = (channel_means(&haze), channel_means(&smoky));
        for c in 0..3 {
            // Equal to the 8-bit rounding.
            assert!(
                (h[c] - s[c]).abs() < 2e-3,
                "channel {c}: {h:?} against {s:?}"
            );
        }
        // Depth-independent: the haze shifts a near pixel and a far pixel of the same clear
        // value alike; the smoke veils the far one more.
        let a = airlight(&clear, &smoky, t).unwrap();
        for (i, (&j, &out)) in clear.iter().zip(&haze).enumerate() {
            let want = srgb::to_linear(j) * t + a[i % 3] * (1.0 - t);
            assert!((srgb::to_linear(out) - want).abs() < 4e-3, "pixel {i}");
        }
    }

    #[test]
    fn clear_air_gives_the_clear_image_and_the_airlight_is_clamped() {
        let (clear, smoky, _) = scene();
        let mut out = vec![0; clear.len()];
        haze_into(&clear, &smoky, 1.0, &mut out);
        assert_eq!(out, clear);
        // A smoky image darker than T̄ allows would need a negative airlight.
        let black = vec![0; clear.len()];
        assert_eq!(airlight(&clear, &black, 0.9), Some([0.0; 3]));
    }
}
