//! GRADE's depth metrics (§5 of the paper), per frame, on pixels with ground truth only.
//!
//! - MAE (m) and AbsRel.
//! - SSIM (Wang et al. 2004: 11 × 11 Gaussian window, σ = 1.5, K1 = 0.01, K2 = 0.03) on
//!   depths normalised to [0, 1] by the metric range, with scikit-image's boundary handling.
//! - Gradient error (DA3): mean L1 difference of horizontal and vertical finite differences
//!   of the normalised depths, over pixel pairs that both have ground truth.
//! - Chamfer distance (m², the sum of the two mean squared nearest-neighbour distances) and
//!   Modified Hausdorff distance (m, the larger mean directed nearest-neighbour distance)
//!   between the back-projected clouds (every second pixel per axis by default). Exact
//!   nearest neighbours, sought outward from each point's own pixel, since both clouds come
//!   from the same pixels, or in k-d trees where a point is far off (`cloud` module).
//! - LPIPS through an ONNX network when one is configured (the `lpips` module, behind the
//!   feature of that name); otherwise absent.
//! - For a method that publishes a per-pixel uncertainty (the `uncertainty` param names its
//!   input): how well it ranks the method's errors ([`uncertainty_against`]: sparsification
//!   curves, AUSE, Spearman).
//!
//! The record these fill and the list of metrics are `gradeflow-eval`'s, shared with
//! `gradeflow eval`, which reads them back.
//!
//! Frames a metric cannot honestly describe are flagged, never zeroed: no ground truth,
//! predictions with missing (non-finite) pixels, constant predictions.
//!
//! The node that computes them on a graph's frames is the [`node`] module; `main` only hands
//! its contract, validation hook and body to `run_node_validated`, and
//! `tests/in_process.rs` runs them in process through `gradeflow_core::testing`.

#![warn(missing_docs)]

pub mod cloud;
mod keep;
#[cfg(feature = "lpips")]
pub mod lpips;
mod lpips_param;
pub mod node;
pub mod ssim;
pub mod summary;
mod truth;

pub use truth::Truth;

use gradeflow_eval::{Flag, FrameMetrics, Metric, Sparsification};

/// `[fx, fy, cx, cy]` in pixels, the camera's `intrinsics` tensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x (pixels).
    pub fx: f32,
    /// Focal length along y (pixels).
    pub fy: f32,
    /// Principal point, x (pixels).
    pub cx: f32,
    /// Principal point, y (pixels).
    pub cy: f32,
}

impl Intrinsics {
    /// The intrinsics of an `intrinsics` tensor; `None` unless it is four values with
    /// positive focal lengths.
    pub fn from_slice(k: &[f32]) -> Option<Self> {
        match *k {
            [fx, fy, cx, cy] if fx > 0.0 && fy > 0.0 => Some(Intrinsics { fx, fy, cx, cy }),
            _ => None,
        }
    }
}

/// How the metrics are computed.
#[derive(Debug, Clone, Copy)]
pub struct MetricsConfig {
    /// Upper end of the [0, max] range that SSIM and GE normalise by, and the depth a
    /// missing prediction pixel counts as ("nothing within range").
    pub max_depth_m: f32,
    /// CD and MHD use the pixels of every `cloud_stride`-th row and column: at 2, a
    /// 128 × 256 frame gives clouds of up to 8,192 points, which keeps all metrics of a
    /// frame within the node's budget (the spacing adds about (stride · z / f)² / 4 to CD).
    pub cloud_stride: usize,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        MetricsConfig {
            // The GRT-indoor radar's maximum range.
            max_depth_m: 11.18,
            cloud_stride: 2,
        }
    }
}

/// All metrics except LPIPS (see [`lpips::Lpips`]) of one `[h, w]` frame. `gt` is NaN where
/// there is no ground truth (REP 118); `pred` may be NaN where a method gives no estimate.
pub fn evaluate(
    pred: &[f32],
    gt: &[f32],
    shape: [usize; 2],
    k: Intrinsics,
    config: &MetricsConfig,
) -> FrameMetrics {
    evaluate_against(pred, &Truth::new(gt, shape, k, config), config)
}

/// How well `sigma`, a method's per-pixel uncertainty, ranks the errors of its prediction
/// `pred` on the pixels with ground truth (a missing prediction pixel counts as the far limit,
/// as in MAE). `None` where the frame has too few such pixels.
pub fn uncertainty_against(
    pred: &[f32],
    sigma: &[f32],
    truth: &Truth,
    config: &MetricsConfig,
) -> Option<Sparsification> {
    assert_eq!(pred.len(), sigma.len(), "one σ per prediction pixel");
    let (mut s, mut e) = (Vec::new(), Vec::new());
    for (((&p, &sd), &g), &v) in pred.iter().zip(sigma).zip(truth.depth).zip(&truth.valid) {
        if v {
            let p = if p.is_finite() { p } else { config.max_depth_m };
            s.push(sd);
            e.push((p - g).abs());
        }
    }
    Sparsification::of(&s, &e)
}

/// [`evaluate`] against a frame's ground truth prepared once for all its methods.
pub fn evaluate_against(pred: &[f32], truth: &Truth, config: &MetricsConfig) -> FrameMetrics {
    let [h, w] = truth.shape;
    assert_eq!(pred.len(), h * w, "prediction size");
    let (gt, valid) = (truth.depth, &truth.valid);
    let mut m = FrameMetrics {
        valid_pixels: truth.valid_pixels,
        ..FrameMetrics::default()
    };
    if m.valid_pixels == 0 {
        m.flags.push(Flag::NoGroundTruth);
        return m;
    }
    let filled: Vec<f32> = pred
        .iter()
        .map(|&p| if p.is_finite() { p } else { config.max_depth_m })
        .collect();
    m.missing_pixels = pred
        .iter()
        .zip(valid)
        .filter(|(p, v)| **v && !p.is_finite())
        .count();
    if m.missing_pixels == m.valid_pixels {
        m.flags.push(Flag::EmptyPrediction);
    } else if m.missing_pixels > 0 {
        m.flags.push(Flag::MissingPixels);
    }
    let (lo, hi) = pred
        .iter()
        .filter(|p| p.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    if m.missing_pixels < m.valid_pixels && lo == hi {
        m.flags.push(Flag::ConstantPrediction);
    }

    let (mut abs, mut rel) = (0.0f64, 0.0f64);
    for ((&p, &g), &v) in filled.iter().zip(gt).zip(valid) {
        if v {
            let e = (p as f64 - g as f64).abs();
            abs += e;
            rel += e / g as f64;
        }
    }
    let n = m.valid_pixels as f64;
    m.values.set(Metric::Mae, Some(abs / n));
    m.values.set(Metric::AbsRel, Some(rel / n));

    // Normalised depths; pixels without ground truth read as far in both images, so they
    // agree there and only border the valid region.
    let pn: Vec<f64> = filled
        .iter()
        .zip(valid)
        .map(|(&p, &v)| if v { truth::normalise(p, config) } else { 1.0 })
        .collect();
    let ssim = ssim::masked_mean(&ssim::ssim_map_against(&pn, &truth.ssim), valid, h, w);
    m.values.set(Metric::Ssim, ssim);
    m.values.set(
        Metric::GradientError,
        gradient_error(&pn, truth.ssim.image(), valid, h, w),
    );

    let pred_cloud = cloud::back_project(
        &filled,
        valid,
        [h, w],
        config.cloud_stride,
        truth.intrinsics,
    );
    if pred_cloud.is_empty() || truth.cloud.is_empty() {
        return m;
    }
    let d = truth.cloud.distances_from_same_pixels(&pred_cloud);
    m.values.set(Metric::Chamfer, Some(d.chamfer()));
    m.values.set(Metric::Mhd, Some(d.modified_hausdorff()));
    m
}

/// Mean |Δp − Δg| over horizontal and vertical neighbour pairs that both have ground truth.
pub fn gradient_error(p: &[f64], g: &[f64], valid: &[bool], h: usize, w: usize) -> Option<f64> {
    let (mut sum, mut count) = (0.0, 0usize);
    let mut pair = |a: usize, b: usize| {
        if valid[a] && valid[b] {
            sum += ((p[b] - p[a]) - (g[b] - g[a])).abs();
            count += 1;
        }
    };
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if x + 1 < w {
                pair(i, i + 1);
            }
            if y + 1 < h {
                pair(i, i + w);
            }
        }
    }
    (count > 0).then(|| sum / count as f64)
}
