//! CD and MHD's nearest-neighbour search two ways side by side in one run, on frames of a
//! simulated split (`gradeflow simulate DIR`): k-d trees both ways (`Cloud::distances_from`)
//! and the grid search outward from each point's pixel (`Cloud::distances_from_same_pixels`,
//! what the metrics node does), asserting they agree bit for bit.
//!
//! The predictions are the ground truth of the next frame (a realistic disagreement), it
//! with uniform noise of ±0.3 m on every pixel, and it a metre farther (a poor method).
//!
//! `cargo build --release --workspace --example cloud_search && target/release/examples/cloud_search DIR [FRAMES]`

use gradeflow_metrics::MetricsConfig;
use gradeflow_metrics::cloud::{Cloud, CloudDistances, back_project};
use rand::{Rng, SeedableRng};
use std::time::Instant;

mod split;

fn main() {
    let (split, n) = split::Split::from_args("cloud_search", 60);
    let (h, w) = (split.h, split.w);
    let config = MetricsConfig::default();
    let fill = |d: f32| if d.is_finite() { d } else { config.max_depth_m };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let names = ["next frame", "±0.3 m noise", "1 m farther"];
    let (mut tree_ms, mut grid_ms) = ([0.0f64; 3], [0.0f64; 3]);
    for i in 0..n {
        let gt = split.depth(i);
        let next: Vec<f32> = split.depth(i + 1).iter().map(|&d| fill(d)).collect();
        let noisy: Vec<f32> = next
            .iter()
            .map(|d| d + rng.random_range(-0.3..0.3))
            .collect();
        let farther: Vec<f32> = next.iter().map(|d| d + 1.0).collect();
        let k = split.intrinsics(i);
        let valid: Vec<bool> = gt.iter().map(|g| g.is_finite() && *g > 0.0).collect();
        let truth = Cloud::back_projected(gt, &valid, [h, w], config.cloud_stride, k);
        if truth.is_empty() {
            continue;
        }
        for (m, pred) in [next, noisy, farther].iter().enumerate() {
            let cloud = back_project(pred, &valid, [h, w], config.cloud_stride, k);
            let timed = |f: &dyn Fn() -> CloudDistances, total: &mut f64| {
                let t = Instant::now();
                let d = std::hint::black_box(f());
                *total += t.elapsed().as_secs_f64() * 1e3;
                d
            };
            let by_tree = || truth.distances_from(&cloud);
            let by_grid = || truth.distances_from_same_pixels(&cloud);
            // Alternate which goes first, so neither always finds the caches warm.
            let (a, b) = if i % 2 == 0 {
                let a = timed(&by_tree, &mut tree_ms[m]);
                (a, timed(&by_grid, &mut grid_ms[m]))
            } else {
                let b = timed(&by_grid, &mut grid_ms[m]);
                (timed(&by_tree, &mut tree_ms[m]), b)
            };
            assert_eq!(a, b, "frame {i}, {}", names[m]);
        }
    }
    println!(
        "{n} frames of {h}x{w}, stride {}: ms per frame",
        config.cloud_stride
    );
    println!("| prediction | k-d trees | grid search | ratio |\n|---|---:|---:|---:|");
    for m in 0..3 {
        let (t, g) = (tree_ms[m] / n as f64, grid_ms[m] / n as f64);
        println!("| {} | {t:.2} | {g:.2} | {:.2} |", names[m], t / g);
    }
}
