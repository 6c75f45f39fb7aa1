//! Whether a refined pixel can be trusted, from the refiner's own samples and the radar it
//! was conditioned on: the node's `valid` mask. A pixel is valid when all three hold:
//!
//! 1. **Its samples agree:** σ ≤ `max_uncertainty_m`.
//! 2. **It stays near Stage 1:** |d − s₁| ≤ max(`stage1_tolerance[0]` m, `stage1_tolerance[1]` · s₁).
//!    The refiner sharpens the radar's coarse depth; a pixel it moved far from it is made up,
//!    by the image or by the prior.
//! 3. **No radar detection says it is too far:** where CFAR detections cover the pixel
//!    (`detections`, NaN elsewhere), d ≤ z + `cfar_margin_m` for the nearest one. A return
//!    nearer than the depth is an obstacle the depth misses. Returns behind it are not
//!    evidence against it: multipath ghosts lie behind walls. Where no detection covers the
//!    pixel, or no detections came, rule 3 says nothing.
//!
//! A pixel whose depth or σ is not finite is invalid.

/// The byte of a valid pixel in the `valid` mask (`mono8`: white); invalid pixels are 0.
pub const VALID: u8 = 255;

/// The thresholds of the three rules.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidityRule {
    /// Rule 1: the largest standard deviation of the samples (metres).
    pub max_uncertainty_m: f32,
    /// Rule 2: the allowed distance from Stage 1, in metres and as a fraction of its depth
    /// (the larger applies).
    pub stage1_tolerance: [f32; 2],
    /// Rule 3: how far beyond a detection the depth may lie (metres).
    pub cfar_margin_m: f32,
}

impl ValidityRule {
    /// Write the mask of `depth` (with its samples' `std`, Stage 1's depth `stage1` and
    /// the CFAR `detections`, when given) into `out`; returns the number of valid pixels.
    pub fn mask(
        &self,
        depth: &[f32],
        std: &[f32],
        stage1: &[f32],
        detections: Option<&[f32]>,
        out: &mut [u8],
    ) -> usize {
        let n = depth.len();
        assert!(std.len() == n && stage1.len() == n && out.len() == n);
        assert!(detections.is_none_or(|d| d.len() == n));
        let [abs_m, rel] = self.stage1_tolerance;
        let mut valid = 0;
        for p in 0..n {
            let (d, s, s1) = (depth[p], std[p], stage1[p]);
            let agrees = s <= self.max_uncertainty_m;
            let near_stage1 = s1.is_finite() && (d - s1).abs() <= abs_m.max(rel * s1);
            let not_beyond_radar =
                detections.is_none_or(|z| !z[p].is_finite() || d <= z[p] + self.cfar_margin_m);
            let ok = d.is_finite() && agrees && near_stage1 && not_beyond_radar;
            out[p] = if ok { VALID } else { 0 };
            valid += usize::from(ok);
        }
        valid
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULE: ValidityRule = ValidityRule {
        max_uncertainty_m: 0.3,
        stage1_tolerance: [0.5, 0.1],
        cfar_margin_m: 0.2,
    };

    fn one(d: f32, s: f32, s1: f32, z: Option<f32>) -> bool {
        let mut out = [0u8];
        let z = z.map(|z| [z]);
        RULE.mask(&[d], &[s], &[s1], z.as_ref().map(|z| &z[..]), &mut out) == 1
    }

    #[test]
    fn each_rule_alone_invalidates_a_pixel() {
        assert!(one(4.0, 0.1, 4.2, Some(4.1)));
        assert!(!one(4.0, 0.31, 4.2, None), "rule 1: the samples disagree");
        assert!(
            !one(4.0, 0.1, 4.6, None),
            "rule 2: 0.6 m from Stage 1 at 4.6 m (tolerance 0.5)"
        );
        assert!(
            one(8.0, 0.1, 8.8, None),
            "rule 2: at 8.8 m the tolerance is 10 %, 0.88 m"
        );
        assert!(
            !one(4.0, 0.1, 4.2, Some(3.7)),
            "rule 3: a return 0.3 m nearer"
        );
        assert!(
            one(4.0, 0.1, 4.2, Some(6.0)),
            "rule 3: a return behind (a ghost) is no evidence"
        );
        assert!(
            one(4.0, 0.1, 4.2, Some(f32::NAN)),
            "rule 3: no detection on this pixel"
        );
        assert!(!one(f32::NAN, 0.1, 4.2, None), "no depth");
        assert!(!one(4.0, f32::NAN, 4.2, None), "no σ");
    }

    #[test]
    fn the_mask_is_255_where_valid_and_counts_its_pixels() {
        let mut out = [7u8; 3];
        let n = RULE.mask(
            &[1.0, 2.0, 3.0],
            &[0.0, 0.5, 0.0],
            &[1.0, 2.0, 3.0],
            None,
            &mut out,
        );
        assert_eq!((n, out), (2, [VALID, 0, VALID]));
    }
}
