//! Per-frame cost of the camera simulator, and a raw dump of one frame for a look:
//!
//! ```text
//! cargo build --release --workspace --example render_timing
//! target/release/examples/render_timing [OUT_PREFIX]
//! ```
use gradeflow_camera::{Camera, Intrinsics};
use gradeflow_scene::Building;
use std::time::Instant;

fn main() {
    let cam = Camera::new(Intrinsics::with_hfov(256, 128, 90.0), 11.18);
    let frames = 100u64;
    let buildings: Vec<Building> = (0..5).map(Building::generate).collect();
    let t0 = Instant::now();
    for f in 0..frames {
        let scene = buildings[(f / 20) as usize].snapshot(f * 7, 10.0, cam.max_depth + 1.0);
        let _ = cam.render_scheduled(&scene, 0.32);
    }
    println!(
        "render: {:.2} ms/frame",
        t0.elapsed().as_secs_f64() * 1e3 / frames as f64
    );
    if let Some(prefix) = std::env::args().nth(1) {
        for (i, (seed, frame)) in [(1u64, 40u64), (2, 300), (3, 123), (4, 777)]
            .into_iter()
            .enumerate()
        {
            let scene = Building::generate(seed).snapshot(frame, 10.0, cam.max_depth + 1.0);
            let (_, r) = cam.render_scheduled(&scene, 0.32);
            std::fs::write(format!("{prefix}{i}.rgb"), &r.rgb).unwrap();
            std::fs::write(format!("{prefix}{i}.clear"), &r.clear).unwrap();
            let d: Vec<u8> = r
                .depth
                .iter()
                .map(|d| {
                    if d.is_nan() {
                        0
                    } else {
                        (255.0 - d / 11.18 * 255.0) as u8
                    }
                })
                .collect();
            std::fs::write(format!("{prefix}{i}.depth"), d).unwrap();
            println!(
                "{i}: ir {:.0} transmission {:.2}",
                r.ir, r.mean_transmission
            );
        }
    }
}
