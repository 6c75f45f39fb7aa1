//! A frame's ground truth, prepared once for every method scored against it: which pixels
//! have ground truth, its normalised image with its SSIM moments, and its cloud with the
//! cloud's grid and k-d tree. Scoring three methods then builds each of these once, not three times.

use crate::cloud::Cloud;
use crate::ssim::Reference;
use crate::{Intrinsics, MetricsConfig};

/// One frame's ground truth, ready to score predictions against.
pub struct Truth<'a> {
    /// Metric depth, NaN where there is none (REP 118).
    pub(crate) depth: &'a [f32],
    pub(crate) shape: [usize; 2],
    pub(crate) intrinsics: Intrinsics,
    /// The pixels with ground truth.
    pub(crate) valid: Vec<bool>,
    pub(crate) valid_pixels: usize,
    /// SSIM's reference: the depth normalised to [0, 1] by the metric range (1, far, where
    /// there is none), with its blurred moments.
    pub(crate) ssim: Reference,
    pub(crate) cloud: Cloud,
}

impl<'a> Truth<'a> {
    /// The ground truth `depth` of an `[h, w]` frame seen through `k`.
    pub fn new(
        depth: &'a [f32],
        [h, w]: [usize; 2],
        k: Intrinsics,
        config: &MetricsConfig,
    ) -> Self {
        assert_eq!(depth.len(), h * w, "ground truth size");
        let valid: Vec<bool> = depth.iter().map(|g| g.is_finite() && *g > 0.0).collect();
        let valid_pixels = valid.iter().filter(|&&v| v).count();
        let normalised: Vec<f64> = depth
            .iter()
            .zip(&valid)
            .map(|(&g, &v)| if v { normalise(g, config) } else { 1.0 })
            .collect();
        Truth {
            ssim: Reference::new(normalised, h, w),
            cloud: Cloud::back_projected(depth, &valid, [h, w], config.cloud_stride, k),
            depth,
            shape: [h, w],
            intrinsics: k,
            valid,
            valid_pixels,
        }
    }
}

/// A depth normalised to [0, 1] by the metric range, as SSIM and GE compare depths.
pub(crate) fn normalise(d: f32, config: &MetricsConfig) -> f64 {
    (d / config.max_depth_m).clamp(0.0, 1.0) as f64
}
