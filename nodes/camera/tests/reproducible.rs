//! The renderer's frames, pinned bit for bit: the datasets the shipped models were scored on
//! were rendered by it, so work on its speed must not change one pixel of them. Each case
//! hashes a frame's smoky RGB, clear RGB, depth and IR reading (SHA-256 of their bytes).
//! A change that is meant to alter the images updates these hashes, and says so.

use gradeflow_camera::{Camera, Intrinsics, MAX_BETA};
use gradeflow_scene::Building;
use sha2::{Digest, Sha256};

/// (building, frame, SHA-256 of the rendered frame), at 10 frames/s, through the building's
/// smoke schedule: clear, light, medium and heavy smoke, white and black, by building.
const FRAMES: [(u64, u64, &str); 6] = [
    (
        0,
        0,
        "091f8134b129ef4fa25ddd468cb31a6be487ad49dff94dad0d484fac022269c7",
    ),
    (
        1,
        40,
        "26f6895c200625eeca9110d48efb5ea77f0e184ca786b6272d318cc4c9ae6446",
    ),
    (
        2,
        300,
        "ff70c7b7b19439f0f43c8b4438d5e3c46ef88b0105bf7b4cfd1c2634c68ed519",
    ),
    (
        3,
        123,
        "55af595e457c1776cc78df95fb4824a66189af753d1c16c553255ae2f8d37c55",
    ),
    (
        1001,
        777,
        "1fbb3b4c3fe8fae84e0e026036ff5d7319a09e902dcbef45a944da8bceb136f4",
    ),
    (
        1006,
        1500,
        "2dad582498bb77ddd6066cfce519ca246bc54fc4a1a32abdf76198b4443c55d1",
    ),
];

/// The frame's hash and its smoke's extinction (1/m).
fn frame_hash(building: u64, frame: u64) -> (String, f32) {
    let cam = Camera::new(Intrinsics::with_hfov(256, 128, 90.0), 11.18);
    let scene = Building::generate(building).snapshot(frame, 10.0, cam.max_depth + 1.0);
    let (smoke, r) = cam.render_scheduled(&scene, MAX_BETA);
    let mut h = Sha256::new();
    h.update(&r.rgb);
    h.update(
        r.clear
            .as_deref()
            .expect("the camera renders the clear view"),
    );
    for d in &r.depth {
        h.update(d.to_le_bytes());
    }
    h.update(r.ir.to_le_bytes());
    h.update(r.mean_transmission.to_le_bytes());
    h.update(smoke.beta.to_le_bytes());
    (format!("{:x}", h.finalize()), smoke.beta)
}

#[test]
fn rendered_frames_are_bit_identical_to_the_pinned_ones() {
    let (got, betas): (Vec<String>, Vec<f32>) =
        FRAMES.iter().map(|&(b, f, _)| frame_hash(b, f)).unzip();
    assert!(
        betas.contains(&0.0) && betas.iter().any(|&b| b > 1.0),
        "the cases cover clear air and heavy smoke: β {betas:?}"
    );
    let mismatched: Vec<String> = FRAMES
        .iter()
        .zip(&got)
        .filter(|((_, _, want), got)| want != got)
        .map(|((b, f, want), got)| format!("building {b} frame {f}: {got}, pinned {want}"))
        .collect();
    assert!(mismatched.is_empty(), "{}", mismatched.join("\n"));
}
