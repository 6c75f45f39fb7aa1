//! Per-frame cost of the camera simulator, and PNGs of a few frames for a look:
//!
//! ```text
//! cargo build --release --workspace --example render_timing
//! target/release/examples/render_timing [OUT_DIR [BETA...]]
//! ```
//!
//! The heap keeps freed memory as a node's does ([`gradeflow_core::heap`]);
//! `GRADEFLOW_HEAP=system` times it on the C library's defaults instead.
//!
//! With `OUT_DIR`, each of four frames is written as `{frame}_clear.png`, `{frame}_depth.png`
//! and, for each `BETA` (1/m, white smoke; default: the building's schedule),
//! `{frame}_beta{BETA}.png`.
use gradeflow_camera::{Camera, Intrinsics, MAX_BETA, Rendered, Smoke};
use gradeflow_core::heap::HeapPolicy;
use gradeflow_scene::Building;
use image::{GrayImage, RgbImage};
use std::path::Path;
use std::time::Instant;

fn save_rgb(path: &Path, cam: &Camera, pixels: &[u8]) {
    let k = &cam.intrinsics;
    RgbImage::from_raw(k.width as u32, k.height as u32, pixels.to_vec())
        .expect("an [h, w, 3] image")
        .save(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn save_depth(path: &Path, cam: &Camera, r: &Rendered) {
    let k = &cam.intrinsics;
    let near_bright = r
        .depth
        .iter()
        .map(|d| {
            if d.is_nan() {
                0
            } else {
                (255.0 - d / cam.max_depth * 255.0) as u8
            }
        })
        .collect();
    GrayImage::from_raw(k.width as u32, k.height as u32, near_bright)
        .expect("an [h, w] image")
        .save(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn main() {
    HeapPolicy::from_env()
        .unwrap_or_else(|e| panic!("{e}"))
        .apply();
    let cam = Camera::new(Intrinsics::with_hfov(256, 128, 90.0), 11.18);
    let frames = 100u64;
    let buildings: Vec<Building> = (0..5).map(Building::generate).collect();
    // As the default graph runs it (no clear view), then with the clear view as well.
    for (label, cam) in [
        (
            "render",
            Camera::new(cam.intrinsics, cam.max_depth).without_clear_view(),
        ),
        (
            "render with clear view",
            Camera::new(cam.intrinsics, cam.max_depth),
        ),
    ] {
        let t0 = Instant::now();
        for f in 0..frames {
            let scene = buildings[(f / 20) as usize].snapshot(f * 7, 10.0, cam.max_depth + 1.0);
            let _ = cam.render_scheduled(&scene, MAX_BETA);
        }
        println!(
            "{label}: {:.2} ms/frame",
            t0.elapsed().as_secs_f64() * 1e3 / frames as f64
        );
    }
    let mut args = std::env::args().skip(1);
    let Some(dir) = args.next() else { return };
    let betas: Vec<f32> = args
        .map(|b| b.parse().unwrap_or_else(|e| panic!("BETA {b:?}: {e}")))
        .collect();
    let dir = Path::new(&dir);
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for (seed, frame) in [(1u64, 40u64), (2, 300), (3, 123), (4, 777)] {
        let scene = Building::generate(seed).snapshot(frame, 10.0, cam.max_depth + 1.0);
        let name = format!("b{seed}f{frame}");
        let (smoke, r) = cam.render_scheduled(&scene, MAX_BETA);
        let clear = r.clear.as_ref().expect("the camera renders the clear view");
        save_rgb(&dir.join(format!("{name}_clear.png")), &cam, clear);
        save_depth(&dir.join(format!("{name}_depth.png")), &cam, &r);
        if betas.is_empty() {
            save_rgb(&dir.join(format!("{name}_scheduled.png")), &cam, &r.rgb);
            println!(
                "{name}: β {:.2} ir {:.0} transmission {:.2}",
                smoke.beta, r.ir, r.mean_transmission
            );
        }
        for &beta in &betas {
            let smoke = Smoke {
                beta,
                time_s: scene.time_s as f32,
                ..Smoke::CLEAR
            };
            let r = cam.render(&scene, &smoke);
            save_rgb(&dir.join(format!("{name}_beta{beta}.png")), &cam, &r.rgb);
            println!(
                "{name} β {beta}: ir {:.0} transmission {:.2}",
                r.ir, r.mean_transmission
            );
        }
    }
}
