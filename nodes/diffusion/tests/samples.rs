//! K samples per frame on the shipped models: batched through one U-Net call per step or
//! run one call each, each is the single-sample refinement with its own seed; the node
//! publishes their median, their spread and a confidence; what cannot be drawn is refused
//! before the first frame, naming the param or the model.

mod common;

use common::{DEPTH, H, W, copy_of_models, models, refused, root, start};
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_diffusion::consistency::{VALID, ValidityRule};
use gradeflow_diffusion::node::frame_seed;
use gradeflow_diffusion::spread::{confidence, summarize};
use gradeflow_diffusion::{
    CheckedModels, DepthDiffusion, ModelFiles, UnetCalls, contract, sample_seed,
};
use gradeflow_onnx::Backend;
use prost::Message;
use tract_onnx::pb::ModelProto;
use tract_onnx::pb::tensor_shape_proto::dimension;

/// A wall receding from 1 m at the left to 9 m at the right, with a near box in the middle.
fn radar_depth() -> Vec<f32> {
    (0..H * W)
        .map(|i| {
            let (r, c) = (i / W, i % W);
            if (40..80).contains(&r) && (100..150).contains(&c) {
                2.0
            } else {
                1.0 + 8.0 * (c as f32 / W as f32)
            }
        })
        .collect()
}

/// The shipped models as the node serves them for `steps` (a distilled student where one is).
fn load(steps: usize, samples: usize) -> DepthDiffusion {
    DepthDiffusion::load(
        &ModelFiles::in_dir(&models()).for_steps(steps),
        steps,
        samples,
        &Backend::Tract,
    )
    .unwrap()
}

/// The same with the U-Net called as `calls` says.
fn load_calling(steps: usize, samples: usize, calls: UnetCalls) -> DepthDiffusion {
    CheckedModels::read(
        &ModelFiles::in_dir(&models()).for_steps(steps),
        steps,
        samples,
        calls,
    )
    .unwrap()
    .into_runnable(&Backend::Tract)
    .unwrap()
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn batched_samples_are_single_sample_refinements_each_with_its_own_seed() {
    let radar = radar_depth();
    let seed = frame_seed(3, 17);
    let mut four = load_calling(8, 4, UnetCalls::Batched);
    let mut batched = vec![0.0; 4 * H * W];
    four.refine(&radar, None, seed, &mut batched).unwrap();
    let mut again = vec![0.0; 4 * H * W];
    four.refine(&radar, None, seed, &mut again).unwrap();
    assert_eq!(batched, again, "deterministic per seed");

    let mut one = load(8, 1);
    let mut single = vec![0.0; H * W];
    for (k, sample) in batched.chunks_exact(H * W).enumerate() {
        one.refine(&radar, None, sample_seed(seed, k), &mut single)
            .unwrap();
        // The same arithmetic batched: equal up to float summation order.
        let diff = max_abs_diff(sample, &single);
        assert!(
            diff < 1e-3,
            "sample {k} differs from its own refinement by {diff} m"
        );
    }
    let spread = max_abs_diff(&batched[..H * W], &batched[H * W..2 * H * W]);
    assert!(
        spread > 1e-4,
        "two samples are identical: the noise is not per sample"
    );
    assert_eq!(
        sample_seed(seed, 0),
        seed,
        "sample 0 is the single-sample draw"
    );
}

#[test]
fn samples_called_one_by_one_are_their_single_sample_refinements_exactly() {
    let radar = radar_depth();
    let seed = frame_seed(3, 17);
    let mut by_one = vec![0.0; 4 * H * W];
    load_calling(8, 4, UnetCalls::PerSample)
        .refine(&radar, None, seed, &mut by_one)
        .unwrap();
    let mut one = load(8, 1);
    let mut single = vec![0.0; H * W];
    for (k, sample) in by_one.chunks_exact(H * W).enumerate() {
        one.refine(&radar, None, sample_seed(seed, k), &mut single)
            .unwrap();
        assert_eq!(sample, &single[..], "sample {k}");
    }
    let mut batched = vec![0.0; 4 * H * W];
    load_calling(8, 4, UnetCalls::Batched)
        .refine(&radar, None, seed, &mut batched)
        .unwrap();
    let diff = max_abs_diff(&by_one, &batched);
    assert!(diff < 1e-3, "one call each and batched differ by {diff} m");
    assert_eq!(
        UnetCalls::suited_to(&Backend::Tract),
        UnetCalls::PerSample,
        "tract's batched convolutions cost more per sample"
    );
}

/// The message of a refusal at start, which is never restarted into.
fn node() -> NodeTest {
    NodeTest::new(contract())
        .graph_dir(root())
        .param("steps", 2)
        .input("radar_depth", DType::F32, fixed(&DEPTH))
}

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 1_000 + frame_id,
        flags: 0,
    }
}

#[test]
fn declaring_the_spread_draws_four_samples_and_publishes_median_std_and_confidence() -> Result<()> {
    let radar = radar_depth();
    let ran = start(
        node()
            .param("seed", 9)
            .param("confidence_scale_m", 0.5)
            .feed_slice("radar_depth", meta(5), &DEPTH, &radar)
            .end("radar_depth"),
    )?;
    let [depth, std, conf] = ["depth", "uncertainty", "confidence"].map(|o| {
        let frames = ran.frames(o).unwrap();
        assert_eq!(frames.len(), 1, "{o}");
        assert_eq!((frames[0].meta(), frames[0].shape()), (meta(5), &DEPTH[..]));
        frames[0].as_slice::<f32>().unwrap().to_vec()
    });
    // Unset `samples` with the spread declared is 4, each from (seed, frame, k).
    let mut four = load(2, 4);
    let mut samples = vec![0.0; 4 * H * W];
    four.refine(&radar, None, frame_seed(9, 5), &mut samples)
        .unwrap();
    let (mut want_depth, mut want_std) = (vec![0.0; H * W], vec![0.0; H * W]);
    summarize(&samples, 4, &mut want_depth, &mut want_std);
    assert_eq!(depth, want_depth);
    assert_eq!(std, want_std);
    assert!(std.iter().all(|s| s.is_finite() && *s >= 0.0));
    assert!(std.iter().any(|s| *s > 0.0), "four draws never disagree");
    for (c, s) in conf.iter().zip(&std) {
        assert_eq!(*c, confidence(*s, 0.5));
        assert!((0.0..=1.0).contains(c));
    }
    Ok(())
}

/// `valid` is the documented rule on the node's own depth and σ against Stage 1 and the
/// detections; `masked_depth` is the depth where valid, NaN elsewhere. A detection nearer than
/// the depth invalidates the pixels it covers.
#[test]
fn valid_is_the_consistency_rule_and_masked_depth_keeps_only_valid_pixels() -> Result<()> {
    let radar = radar_depth();
    // A reflector 0.5 m ahead over rows 0–9, and no detection elsewhere.
    let detections: Vec<f32> = (0..H * W)
        .map(|i| if i < 10 * W { 0.5 } else { f32::NAN })
        .collect();
    let ran = start(
        node()
            .input("detections", DType::F32, fixed(&DEPTH))
            .param("max_uncertainty_m", 0.05)
            .feed_slice("radar_depth", meta(2), &DEPTH, &radar)
            .feed_slice("detections", meta(2), &DEPTH, &detections)
            .end("radar_depth")
            .end("detections"),
    )?;
    let one = |o: &str| &ran.frames(o).unwrap()[0];
    let depth = one("depth").as_slice::<f32>()?.to_vec();
    let std = one("uncertainty").as_slice::<f32>()?.to_vec();
    let valid = one("valid");
    assert_eq!(valid.shape(), DEPTH);
    let valid = valid.as_slice::<u8>()?;
    let rule = ValidityRule {
        max_uncertainty_m: 0.05,
        stage1_tolerance: [0.5, 0.15],
        cfar_margin_m: 0.3,
    };
    let mut want = vec![0u8; H * W];
    let n = rule.mask(&depth, &std, &radar, Some(&detections), &mut want);
    assert_eq!(valid, want);
    assert!(
        valid[..10 * W].iter().all(|v| *v == 0),
        "the near reflector's rows"
    );
    assert!(
        n > 0 && n < H * W - 10 * W,
        "{n} valid pixels: the rule should split this frame"
    );
    let masked = one("masked_depth").as_slice::<f32>()?.to_vec();
    for ((m, d), v) in masked.iter().zip(&depth).zip(valid) {
        if *v == VALID {
            assert_eq!(m, d);
        } else {
            assert!(m.is_nan());
        }
    }
    Ok(())
}

#[test]
fn a_spread_of_one_sample_zero_steps_with_samples_and_a_fixed_batch_unet_are_refused() {
    let one = refused(node().param("samples", 1));
    assert!(
        one.contains("param \"samples\"") && one.contains("uncertainty"),
        "{one}"
    );
    let zero = refused(
        node()
            .param("steps", 0)
            .param("samples", 3)
            .without_output("uncertainty")
            .without_output("confidence")
            .without_output("valid")
            .without_output("masked_depth"),
    );
    assert!(
        zero.contains("param \"samples\"") && zero.contains("0 steps"),
        "{zero}"
    );

    // The U-Net the node serves for its steps with its batch fixed at 1, as a static-shape
    // export writes it.
    let dir = copy_of_models();
    let unet = ModelFiles::in_dir(dir.path()).for_steps(2).unet;
    let unet_name = unet.file_name().unwrap().to_str().unwrap().to_string();
    let mut model = ModelProto::decode(&std::fs::read(&unet).unwrap()[..]).unwrap();
    let graph = model.graph.as_mut().unwrap();
    let mut fixed_any = false;
    for value in graph.input.iter_mut().chain(graph.output.iter_mut()) {
        let Some(tract_onnx::pb::type_proto::Value::TensorType(t)) =
            value.r#type.as_mut().and_then(|t| t.value.as_mut())
        else {
            continue;
        };
        for d in &mut t.shape.as_mut().unwrap().dim {
            if matches!(d.value, Some(dimension::Value::DimParam(_))) {
                d.value = Some(dimension::Value::DimValue(1));
                fixed_any = true;
            }
        }
    }
    assert!(fixed_any, "the shipped U-Net has a symbolic batch");
    std::fs::write(&unet, model.encode_to_vec()).unwrap();
    let fixed_batch = refused(
        node()
            .param("models", dir.path().to_str().unwrap())
            .param("batched", true),
    );
    assert!(
        fixed_batch.contains("param \"models\"")
            && fixed_batch.contains(&unet_name)
            && fixed_batch.contains("batch axis symbolic"),
        "{fixed_batch}"
    );
    // One sample still runs on it, and so do four called one by one, tract's default.
    let files = ModelFiles::in_dir(dir.path()).for_steps(2);
    assert!(DepthDiffusion::load(&files, 2, 1, &Backend::Tract).is_ok());
    assert!(DepthDiffusion::load(&files, 2, 4, &Backend::Tract).is_ok());
}

/// A directory's distilled student (`unet_<N>step.onnx`) serves its own step count; every
/// other count, and that one with `distilled = false` (the undistilled control), is served by
/// `unet.onnx`, here made unreadable to show which file is read.
#[test]
fn a_distilled_student_serves_its_step_count() {
    let dir = copy_of_models();
    let student = dir.path().join("unet_2step.onnx");
    std::fs::copy(dir.path().join("unet.onnx"), &student).unwrap();
    std::fs::write(dir.path().join("unet.onnx"), b"not an ONNX file").unwrap();
    let files = || ModelFiles::in_dir(dir.path());
    assert_eq!(files().for_steps(2).unet, student);
    assert!(DepthDiffusion::load(&files().for_steps(2), 2, 1, &Backend::Tract).is_ok());
    let teacher = DepthDiffusion::load(&files().for_steps(8), 8, 1, &Backend::Tract)
        .err()
        .expect("unet.onnx is not a model")
        .to_string();
    assert!(teacher.contains("unet.onnx"), "{teacher}");
    let models = dir.path().to_str().unwrap();
    assert!(start(node().param("models", models).end("radar_depth")).is_ok());
    let undistilled = refused(node().param("models", models).param("distilled", false));
    assert!(
        undistilled.contains("param \"models\"") && undistilled.contains("unet.onnx"),
        "{undistilled}"
    );
}

/// `fast_autoencoder` serves the autoencoder distilled from the frozen one
/// (`vae_*_fast.onnx`), here shown by making the frozen files unreadable; without the
/// distilled files the param is refused, naming the missing one.
#[test]
fn fast_autoencoder_serves_the_distilled_autoencoder() {
    let dir = copy_of_models();
    for frozen in ["vae_encoder.onnx", "vae_decoder.onnx"] {
        std::fs::write(dir.path().join(frozen), b"not an ONNX file").unwrap();
    }
    let models = dir.path().to_str().unwrap();
    let fast = || {
        node()
            .param("models", models)
            .param("fast_autoencoder", true)
    };
    assert!(start(fast().end("radar_depth")).is_ok());
    let frozen = refused(node().param("models", models));
    assert!(frozen.contains("vae_encoder.onnx"), "{frozen}");
    std::fs::remove_file(dir.path().join("vae_decoder_fast.onnx")).unwrap();
    let missing = refused(fast());
    assert!(
        missing.contains("param \"fast_autoencoder\"") && missing.contains("vae_decoder_fast.onnx"),
        "{missing}"
    );
}
