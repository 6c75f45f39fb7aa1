//! The metrics against independent references: SSIM against scikit-image's golden vectors,
//! Chamfer and Modified Hausdorff against brute force, and the flags on bad predictions.

use gradeflow_eval::{Flag, Metric};
use gradeflow_metrics::cloud::{Cloud, CloudDistances};
use gradeflow_metrics::ssim::{masked_mean, ssim_map};
use gradeflow_metrics::{Intrinsics, MetricsConfig, evaluate};
use rand::{Rng, SeedableRng};
use serde::Deserialize;

#[derive(Deserialize)]
struct Golden {
    cases: Vec<SsimCase>,
}

#[derive(Deserialize)]
struct SsimCase {
    kind: String,
    h: usize,
    w: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    mssim: f64,
    map: Vec<f64>,
}

#[test]
fn ssim_matches_scikit_image() {
    let golden: Golden = serde_json::from_str(include_str!("golden/ssim.json")).unwrap();
    assert_eq!(golden.cases.len(), 3);
    for c in &golden.cases {
        let map = ssim_map(&c.a, &c.b, c.h, c.w);
        let worst = map
            .iter()
            .zip(&c.map)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{}: SSIM map differs by {worst}", c.kind);
        let mean = masked_mean(&map, &vec![true; c.h * c.w], c.h, c.w).unwrap();
        assert!(
            (mean - c.mssim).abs() < 1e-9,
            "{}: {mean} vs {}",
            c.kind,
            c.mssim
        );
    }
}

fn brute(a: &[[f32; 3]], b: &[[f32; 3]]) -> (f64, f64) {
    let directed = |from: &[[f32; 3]], to: &[[f32; 3]]| {
        let (mut sq, mut lin) = (0.0, 0.0);
        for p in from {
            let d = to
                .iter()
                .map(|q| (0..3).map(|i| ((p[i] - q[i]) as f64).powi(2)).sum::<f64>())
                .fold(f64::INFINITY, f64::min);
            sq += d;
            lin += d.sqrt();
        }
        (sq / from.len() as f64, lin / from.len() as f64)
    };
    let (sq_ab, ab) = directed(a, b);
    let (sq_ba, ba) = directed(b, a);
    (sq_ab + sq_ba, ab.max(ba))
}

#[test]
fn chamfer_and_mhd_match_brute_force_with_duplicates() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    for (na, nb) in [(1, 1), (7, 300), (500, 120), (2000, 2000)] {
        let mut cloud = |n: usize| -> Vec<[f32; 3]> {
            let mut v: Vec<[f32; 3]> = (0..n)
                .map(|_| {
                    [
                        rng.random_range(-5.0..5.0),
                        rng.random_range(-2.0..2.0),
                        rng.random_range(0.2..11.0),
                    ]
                })
                .collect();
            // Back-projected depth repeats points (flat walls at the far plane); so do these.
            for i in (0..n).step_by(3) {
                v[i] = v[0];
            }
            v
        };
        let (a, b) = (cloud(na), cloud(nb));
        let d = CloudDistances::between(&a, &b);
        let (cd, mhd) = brute(&a, &b);
        assert!(
            (d.chamfer() - cd).abs() <= 1e-5 * cd.max(1e-6),
            "{na}x{nb}: CD {} vs {cd}",
            d.chamfer()
        );
        assert!(
            (d.modified_hausdorff() - mhd).abs() <= 1e-5 * mhd.max(1e-6),
            "{na}x{nb}: MHD"
        );
    }
    let same = vec![[1.0f32, 2.0, 3.0]; 100];
    let d = CloudDistances::between(&same, &same);
    assert_eq!((d.chamfer(), d.modified_hausdorff()), (0.0, 0.0));
}

const H: usize = 32;
const W: usize = 48;
const K: Intrinsics = Intrinsics {
    fx: 24.0,
    fy: 24.0,
    cx: 24.0,
    cy: 16.0,
};

fn scene() -> Vec<f32> {
    (0..H * W)
        .map(|i| {
            let (y, x) = (i / W, i % W);
            if y < 4 {
                f32::NAN
            } else {
                2.0 + 0.1 * x as f32 + if x > 30 { 3.0 } else { 0.0 }
            }
        })
        .collect()
}

#[test]
fn a_perfect_prediction_scores_perfectly_on_valid_pixels_only() {
    let gt = scene();
    // Garbage where there is no ground truth must not count.
    let pred: Vec<f32> = gt
        .iter()
        .map(|g| if g.is_nan() { 100.0 } else { *g })
        .collect();
    let m = evaluate(&pred, &gt, [H, W], K, &MetricsConfig::default());
    assert_eq!(m.valid_pixels, (H - 4) * W);
    assert!(m.flags.is_empty(), "{:?}", m.flags);
    assert_eq!(m.values.get(Metric::Mae), Some(0.0));
    assert_eq!(m.values.get(Metric::AbsRel), Some(0.0));
    assert_eq!(m.values.get(Metric::Chamfer), Some(0.0));
    assert_eq!(m.values.get(Metric::Mhd), Some(0.0));
    assert_eq!(m.values.get(Metric::GradientError), Some(0.0));
    assert!((m.values.get(Metric::Ssim).unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(m.values.get(Metric::Lpips), None, "LPIPS is never made up");
}

#[test]
fn an_offset_is_measured_in_metres() {
    let gt = scene();
    let pred: Vec<f32> = gt.iter().map(|g| g + 0.5).collect();
    let m = evaluate(&pred, &gt, [H, W], K, &MetricsConfig::default());
    assert!((m.values.get(Metric::Mae).unwrap() - 0.5).abs() < 1e-6);
    assert!(
        m.values.get(Metric::GradientError).unwrap() < 1e-6,
        "a constant offset keeps the gradients"
    );
    assert!(
        m.values.get(Metric::Chamfer).unwrap() > 0.0 && m.values.get(Metric::Ssim).unwrap() < 1.0
    );
}

#[test]
fn empty_nan_and_constant_predictions_are_flagged_not_zeroed() {
    let gt = scene();
    let config = MetricsConfig::default();
    let empty = vec![f32::NAN; H * W];
    let m = evaluate(&empty, &gt, [H, W], K, &config);
    assert_eq!(m.flags, [Flag::EmptyPrediction]);
    assert_eq!(m.missing_pixels, m.valid_pixels);
    assert!(
        m.values.get(Metric::Mae).unwrap() > 1.0,
        "missing pixels count as the far limit, never as zero error"
    );

    let mut holes = gt.clone();
    holes[10 * W..12 * W].fill(f32::NAN);
    let m = evaluate(&holes, &gt, [H, W], K, &config);
    assert_eq!(m.flags, [Flag::MissingPixels]);
    assert_eq!(m.missing_pixels, 2 * W);

    let constant = vec![4.0; H * W];
    let m = evaluate(&constant, &gt, [H, W], K, &config);
    assert_eq!(m.flags, [Flag::ConstantPrediction]);
    assert!(
        m.values.get(Metric::Ssim).unwrap().is_finite()
            && m.values.get(Metric::GradientError).unwrap() > 0.0
    );

    let no_truth = vec![f32::NAN; H * W];
    let m = evaluate(&gt, &no_truth, [H, W], K, &config);
    assert_eq!(m.flags, [Flag::NoGroundTruth]);
    assert_eq!(
        (
            m.values.get(Metric::Mae),
            m.values.get(Metric::Ssim),
            m.values.get(Metric::Chamfer)
        ),
        (None, None, None)
    );
}

#[derive(Deserialize)]
struct LpipsGolden {
    cases: Vec<LpipsCase>,
}

#[derive(Deserialize)]
struct LpipsCase {
    a: Vec<f64>,
    b: Vec<f64>,
    lpips: f64,
}

#[cfg(feature = "lpips")]
#[test]
fn lpips_plumbing_matches_the_lpips_package_on_a_small_fixed_network() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let mut lp = gradeflow_metrics::lpips::Lpips::load(&dir.join("lpips_tiny.onnx")).unwrap();
    assert_eq!(lp.size(), [32, 64]);
    let golden: LpipsGolden = serde_json::from_str(include_str!("golden/lpips.json")).unwrap();
    for c in &golden.cases {
        let d = lp.distance(&c.a, &c.b).unwrap();
        assert!(
            (d - c.lpips).abs() <= 1e-5 * c.lpips.max(1e-3),
            "{d} vs {}",
            c.lpips
        );
    }
    // Identical images are at distance zero.
    assert!(
        lp.distance(&golden.cases[0].a, &golden.cases[0].a)
            .unwrap()
            .abs()
            < 1e-7
    );
    // A network without the contract's inputs is refused, naming the file.
    let other = dir.join("../../../../models/grade-sim/vae_encoder.onnx");
    let err = gradeflow_metrics::lpips::Lpips::load(&other)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("vae_encoder.onnx") && err.contains("`in0`"),
        "{err}"
    );
}

#[test]
fn cloud_distances_of_back_projected_frames_match_brute_force() {
    // CD and MHD as `evaluate` computes them, the ground truth's cloud shared across
    // methods: near and far predictions, noise, holes, points behind the camera and every
    // cloud stride, against brute force, and the grid search against the k-d trees.
    let gt = scene();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let noisy: Vec<f32> = gt.iter().map(|g| g + rng.random_range(-0.3..0.3)).collect();
    let far: Vec<f32> = gt.iter().map(|g| g + 4.0).collect();
    let near: Vec<f32> = gt.iter().map(|g| g * 0.9).collect();
    let holes: Vec<f32> = (0..H * W)
        .map(|i| {
            if (i / W).is_multiple_of(3) {
                f32::NAN
            } else {
                gt[i] - 0.1
            }
        })
        .collect();
    // A method that puts some points behind the camera.
    let behind: Vec<f32> = (0..H * W)
        .map(|i| if i % 7 == 0 { -gt[i] } else { gt[i] + 0.05 })
        .collect();
    let config = MetricsConfig {
        cloud_stride: 1,
        ..MetricsConfig::default()
    };
    for (name, pred) in [
        ("noisy", noisy),
        ("far", far),
        ("near", near),
        ("holes", holes),
        ("behind", behind),
    ] {
        for stride in [1, 2, 3] {
            let config = MetricsConfig {
                cloud_stride: stride,
                ..config
            };
            let m = evaluate(&pred, &gt, [H, W], K, &config);
            let valid: Vec<bool> = gt.iter().map(|g| g.is_finite() && *g > 0.0).collect();
            let filled: Vec<f32> = pred
                .iter()
                .map(|&p| if p.is_finite() { p } else { config.max_depth_m })
                .collect();
            let a = gradeflow_metrics::cloud::back_project(&filled, &valid, [H, W], stride, K);
            let b = gradeflow_metrics::cloud::back_project(&gt, &valid, [H, W], stride, K);
            let (cd, mhd) = brute(&a, &b);
            // The grid search finds the k-d tree's distances bit for bit.
            let truth = Cloud::back_projected(&gt, &valid, [H, W], stride, K);
            assert_eq!(
                truth.distances_from_same_pixels(&a),
                truth.distances_from(&a),
                "{name} /{stride}"
            );
            let got = |k: Metric| m.values.get(k).unwrap();
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-5 * y.max(1e-6);
            assert!(
                close(got(Metric::Chamfer), cd),
                "{name} /{stride}: CD {} vs {cd}",
                got(Metric::Chamfer)
            );
            assert!(
                close(got(Metric::Mhd), mhd),
                "{name} /{stride}: MHD {} vs {mhd}",
                got(Metric::Mhd)
            );
        }
    }
}
