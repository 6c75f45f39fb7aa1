//! The node's body in this process, fed images and smoke readings through
//! `gradeflow_core::testing`: each mode's image, the same for the same (seed, frame), and
//! the inputs a mode needs or does not use refused at start, naming the input.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed, refusal};
use gradeflow_rgb_control::{contract, haze, run, validate};

const IMAGE: [u64; 3] = [4, 6, 3];

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 1_000 + frame_id,
        flags: 0,
    }
}

/// A gradient clear image and a brighter, flatter smoky one.
fn images() -> (Vec<u8>, Vec<u8>) {
    let clear: Vec<u8> = (0..72).map(|i| (i * 3) as u8).collect();
    let smoky = clear.iter().map(|&c| 120 + c / 3).collect();
    (clear, smoky)
}

fn node(mode: &str) -> NodeTest {
    NodeTest::new(contract())
        .param("mode", mode)
        .input("clear", DType::U8, fixed(&IMAGE))
}

fn start(test: NodeTest) -> Result<Run> {
    test.run_validated(validate, run)
}

/// The images `mode` publishes for frames 0 and 1 of the same clear image.
fn two_frames(mode: &str, seed: i64) -> Vec<Vec<u8>> {
    let (clear, _) = images();
    let ran = start(
        node(mode)
            .param("seed", seed)
            .feed("clear", meta(0), &IMAGE, &clear)
            .feed("clear", meta(1), &IMAGE, &clear)
            .end("clear"),
    )
    .unwrap();
    let out = ran.frames("rgb").unwrap();
    assert!(out.iter().all(|f| f.shape() == IMAGE));
    out.iter().map(|f| f.bytes().to_vec()).collect()
}

#[test]
fn blank_overexposed_and_noise_draw_per_seed_and_frame() {
    assert!(two_frames("blank", 0).iter().flatten().all(|&v| v == 0));
    let over = two_frames("overexposed", 0);
    assert!(over.iter().flatten().all(|&v| v >= 200));
    assert_ne!(over[0], over[1], "each frame draws its own");
    assert_eq!(
        over,
        two_frames("overexposed", 0),
        "and the same in every run"
    );
    assert_ne!(over, two_frames("overexposed", 1));
    let (clear, _) = images();
    let noisy = two_frames("noise", 0);
    assert_ne!(noisy[0], clear);
    // Still the clear image underneath: correlated with it.
    let mean_shift: f64 = noisy[0]
        .iter()
        .zip(&clear)
        .map(|(&n, &c)| (n as f64 - c as f64).abs())
        .sum::<f64>()
        / clear.len() as f64;
    assert!(mean_shift > 10.0 && mean_shift < 80.0, "{mean_shift}");
}

#[test]
fn haze_mixes_the_clear_image_at_the_frames_mean_transmission() -> Result<()> {
    let (clear, smoky) = images();
    let ran = start(
        node("haze")
            .input("rgb", DType::U8, fixed(&IMAGE))
            .input("smoke", DType::F32, fixed(&[3]))
            .feed("clear", meta(0), &IMAGE, &clear)
            .feed("rgb", meta(0), &IMAGE, &smoky)
            .feed_slice("smoke", meta(0), &[3], &[5000.0f32, 0.3, 0.4])
            .feed("clear", meta(1), &IMAGE, &clear)
            .feed("rgb", meta(1), &IMAGE, &clear)
            .feed_slice("smoke", meta(1), &[3], &[400.0f32, 0.0, 1.0])
            .end("clear")
            .end("rgb")
            .end("smoke"),
    )?;
    let out = ran.frames("rgb")?;
    assert_eq!(out.len(), 2);
    let mut want = vec![0; clear.len()];
    haze::haze_into(&clear, &smoky, 0.4, &mut want);
    assert_eq!(out[0].bytes(), want);
    assert_ne!(out[0].bytes(), clear);
    assert_eq!(out[1].bytes(), clear, "clear air: the clear image");
    Ok(())
}

fn refused(test: NodeTest) -> String {
    refusal(start(test.end("clear")))
}

#[test]
fn inputs_a_mode_needs_or_ignores_are_refused_by_name() {
    let haze = refused(node("haze").input("rgb", DType::U8, fixed(&IMAGE)));
    assert!(haze.contains("smoke") && haze.contains("haze"), "{haze}");
    let blank = refused(node("blank").input("smoke", DType::F32, fixed(&[3])));
    assert!(
        blank.contains("inputs.smoke") && blank.contains("disconnect"),
        "{blank}"
    );
    let fog = refused(node("fog"));
    assert!(fog.contains("mode") && fog.contains("haze"), "{fog}");
    let sigma = refused(node("noise").param("noise_sigma", 0.0));
    assert!(sigma.contains("noise_sigma"), "{sigma}");
}
