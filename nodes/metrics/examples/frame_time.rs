//! Time the metrics (without LPIPS) of three methods on one 128 × 256 frame, on one core,
//! over frames of a simulated split (`gradeflow simulate DIR`), two ways side by side in
//! the same run: each method scored alone (`evaluate`: the ground truth's structures
//! rebuilt per method), and against the frame's ground truth prepared once for the three
//! (`Truth` + `evaluate_against`, what the metrics node does).
//!
//! The three predictions are the ground truth of the next frame (a realistic amount of
//! disagreement), it with every fourth row missing, and it a metre farther (a poor method).
//!
//! `cargo build --release --workspace --example frame_time && target/release/examples/frame_time DIR [FRAMES]`

use gradeflow_metrics::{MetricsConfig, Truth, evaluate, evaluate_against};
use std::time::Instant;

mod split;

fn main() {
    let (split, n) = split::Split::from_args("frame_time", 200);
    let (h, w) = (split.h, split.w);
    let config = MetricsConfig::default();
    let (mut alone, mut shared) = (vec![], vec![]);
    for i in 0..n {
        let gt = split.depth(i);
        let next = split.depth(i + 1);
        let holes: Vec<f32> = (0..h * w)
            .map(|j| {
                if (j / w).is_multiple_of(4) {
                    f32::NAN
                } else {
                    next[j]
                }
            })
            .collect();
        let farther: Vec<f32> = next.iter().map(|d| d + 1.0).collect();
        let preds = [next, &holes[..], &farther[..]];
        let k = split.intrinsics(i);
        // Alternate which way goes first, so neither always finds the caches warm.
        for turn in 0..2 {
            if (turn + i) % 2 == 0 {
                let t = Instant::now();
                for p in preds {
                    std::hint::black_box(evaluate(p, gt, [h, w], k, &config));
                }
                alone.push(t.elapsed().as_secs_f64() * 1e3);
            } else {
                let t = Instant::now();
                let truth = Truth::new(gt, [h, w], k, &config);
                for p in preds {
                    std::hint::black_box(evaluate_against(p, &truth, &config));
                }
                shared.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    let median = |t: &mut Vec<f64>| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let (a, s) = (median(&mut alone), median(&mut shared));
    println!(
        "{n} frames of {h}x{w}, three methods per frame, all metrics but LPIPS: median {a:.2} ms scored alone, {s:.2} ms against a shared ground truth ({:.2}×)",
        a / s
    );
}
