//! The sRGB transfer function (IEC 61966-2-1), so that haze mixes light, not 8-bit codes:
//! the camera's images are sRGB-encoded.

/// An 8-bit sRGB code to linear light in [0, 1].
pub fn to_linear(code: u8) -> f32 {
    let v = code as f32 / 255.0;
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear light (clamped to [0, 1]) to the nearest 8-bit sRGB code.
pub fn from_linear(l: f32) -> u8 {
    let l = l.clamp(0.0, 1.0);
    let v = if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    (v * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips_and_mid_grey_is_a_fifth_of_the_light() {
        for c in 0..=255u8 {
            assert_eq!(from_linear(to_linear(c)), c);
        }
        // sRGB 128 is about 21.6 % of full linear light.
        assert!((to_linear(128) - 0.2158).abs() < 1e-3, "{}", to_linear(128));
        assert_eq!((from_linear(-1.0), from_linear(2.0)), (0, 255));
    }
}
