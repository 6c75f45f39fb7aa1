//! Time all metrics (without LPIPS) of one 128 × 256 frame on one core, over frames of the
//! simulated test split: `cargo build --release --workspace --example frame_time &&
//! target/release/examples/frame_time /work/data/test-raw [frames]` (a `gradeflow simulate` directory; the prediction is the
//! ground truth of the next frame, a realistic amount of disagreement).

use gradeflow_metrics::{Intrinsics, MetricsConfig, evaluate};
use std::time::Instant;

fn read_f32(path: &std::path::Path) -> (Vec<u64>, Vec<f32>) {
    let bytes = std::fs::read(path).expect("read .npy");
    let npy = npyz::NpyFile::new(&bytes[..]).expect("parse .npy");
    let shape = npy.shape().to_vec();
    (shape, npy.into_vec::<f32>().expect("float32 .npy"))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(args.next().expect("usage: frame_time DIR [FRAMES]"));
    let frames: usize = args.next().map_or(200, |s| s.parse().expect("FRAMES"));
    let (shape, depth) = read_f32(&dir.join("depth.npy"));
    let (_, k) = read_f32(&dir.join("intrinsics.npy"));
    let (h, w) = (shape[1] as usize, shape[2] as usize);
    let n = (shape[0] as usize - 1).min(frames);
    let config = MetricsConfig::default();
    let mut times = Vec::with_capacity(n);
    for i in 0..n {
        let gt = &depth[i * h * w..(i + 1) * h * w];
        let pred = &depth[(i + 1) * h * w..(i + 2) * h * w];
        let k = Intrinsics::from_slice(&k[i * 4..i * 4 + 4]).expect("intrinsics");
        let t = Instant::now();
        let m = evaluate(pred, gt, [h, w], k, &config);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(m);
    }
    times.sort_by(f64::total_cmp);
    let q = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
    println!(
        "{n} frames of {h}x{w}: median {:.2} ms, p90 {:.2} ms, max {:.2} ms per frame (all metrics but LPIPS)",
        q(0.5),
        q(0.9),
        times[times.len() - 1]
    );
}
