//! The node's body in this process, fed radar depth and guidance through
//! `gradeflow_core::testing`, on the shipped models: each frame is the pipeline's
//! refinement with that frame's seed, guided when its residuals arrived and flagged when
//! they did not.

mod common;

use common::{DEPTH, H, W, models, refused, root, start};
use gradeflow_core::graph::AlignPolicy;
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_diffusion::node::frame_seed;
use gradeflow_diffusion::{
    CheckedModels, DepthDiffusion, DepthNormalization, ModelFiles, UnetCalls, contract,
};
use gradeflow_onnx::Backend;
use gradeflow_onnx::parity::read_npy;

/// The packed guidance the shipped U-Net takes (what `rgb_guidance` publishes).
fn guidance_len() -> u64 {
    CheckedModels::read(&ModelFiles::in_dir(&models()), 1, 1, UnetCalls::Batched)
        .unwrap()
        .guidance_len() as u64
}

/// A wall receding from 1 m at the left to 9 m at the right.
fn radar_depth() -> Vec<f32> {
    (0..H * W)
        .map(|i| 1.0 + 8.0 * ((i % W) as f32 / W as f32))
        .collect()
}

/// The U-Net's parity residuals, packed in its input order as the RGB branch packs them.
fn guidance(d: &DepthDiffusion) -> Vec<f32> {
    let dir = models().join("parity/unet");
    let packed: Vec<f32> = d
        .guidance_inputs()
        .flat_map(|s| read_npy(&dir.join(format!("in.{}.npy", s.name))).unwrap())
        .collect();
    assert_eq!(packed.len(), d.guidance_len());
    packed
}

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 7_000 + frame_id,
        flags: 0,
    }
}

/// A graph that declares only `depth`: one sample per frame.
fn depth_only(test: NodeTest) -> NodeTest {
    test.without_output("uncertainty")
        .without_output("confidence")
        .without_output("valid")
        .without_output("masked_depth")
}

/// The pipeline run directly: `steps` DDIM steps, frame `frame_id`'s seed.
fn refined(
    d: &mut DepthDiffusion,
    radar: &[f32],
    guidance: Option<&[f32]>,
    seed: u64,
    frame_id: u64,
) -> Vec<f32> {
    let mut out = vec![0.0; H * W];
    d.refine(radar, guidance, frame_seed(seed, frame_id), &mut out)
        .unwrap();
    out
}

#[test]
fn radar_only_frames_are_refined_with_their_own_seed_inside_the_depth_range() -> Result<()> {
    let radar = radar_depth();
    let ran = start(depth_only(
        NodeTest::new(contract())
            .graph_dir(root())
            .param("seed", 11)
            .input("radar_depth", DType::F32, fixed(&DEPTH))
            .feed_slice("radar_depth", meta(3), &DEPTH, &radar)
            .feed_slice("radar_depth", meta(4), &DEPTH, &radar)
            .end("radar_depth"),
    ))?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 2);
    // The node's defaults: the shipped models, 8 steps.
    let mut d =
        DepthDiffusion::load(&ModelFiles::in_dir(&models()), 8, 1, &Backend::Tract).unwrap();
    let range = DepthNormalization::from_file(&models().join("depth_normalization.json")).unwrap();
    for (frame, id) in out.iter().zip([3, 4]) {
        // Not guided, so never degraded for want of guidance.
        assert_eq!(frame.meta(), meta(id));
        assert_eq!(frame.shape(), DEPTH);
        let got = frame.as_slice::<f32>()?;
        assert_eq!(got, refined(&mut d, &radar, None, 11, id), "frame {id}");
        assert!(
            got.iter().all(|v| (range.min_m..=range.max_m).contains(v)),
            "decoded depth stays within the normalisation range"
        );
    }
    assert_ne!(
        out[0].as_slice::<f32>()?,
        out[1].as_slice::<f32>()?,
        "each frame draws its own noise"
    );
    assert!(ran.ended("depth")?);
    Ok(())
}

#[test]
fn guidance_steers_a_frame_and_a_frame_without_it_is_radar_only_and_degraded() -> Result<()> {
    let mut d = DepthDiffusion::load(
        &ModelFiles::in_dir(&models()).for_steps(2),
        2,
        1,
        &Backend::Tract,
    )
    .unwrap();
    let radar = radar_depth();
    let g = guidance(&d);
    let k = g.len() as u64;
    // As in graph.toml: a camera frame that never comes leaves a partial set.
    let ran = start(depth_only(
        NodeTest::new(contract())
            .graph_dir(root())
            .param("steps", 2)
            .align(20, AlignPolicy::Partial)
            .input("radar_depth", DType::F32, fixed(&DEPTH))
            .input("guidance", DType::F32, fixed(&[k]))
            .feed_slice("radar_depth", meta(0), &DEPTH, &radar)
            .feed_slice("radar_depth", meta(1), &DEPTH, &radar)
            .end("radar_depth")
            .feed_slice("guidance", meta(0), &[k], &g)
            .end("guidance"),
    ))?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 2);
    assert_eq!(out[0].meta(), meta(0));
    let guided = refined(&mut d, &radar, Some(&g), 0, 0);
    assert_eq!(out[0].as_slice::<f32>()?, guided);
    assert_ne!(
        guided,
        refined(&mut d, &radar, None, 0, 0),
        "guidance counts"
    );
    assert_eq!(
        out[1].meta().flags,
        flags::PARTIAL_INPUTS | flags::DEGRADED,
        "no guidance: degraded"
    );
    assert_eq!(
        out[1].as_slice::<f32>()?,
        refined(&mut d, &radar, None, 0, 1)
    );
    Ok(())
}

/// `steps = 0` is D(E(radar_depth)): the shipped encoder and decoder run one after the
/// other on the normalised radar depth, with no noise (every frame and seed the same).
#[test]
fn zero_steps_encode_and_decode_only() -> Result<()> {
    let radar = radar_depth();
    let ran = start(
        node(&DEPTH)
            .param("steps", 0)
            .param("seed", 5)
            .feed_slice("radar_depth", meta(3), &DEPTH, &radar)
            .feed_slice("radar_depth", meta(4), &DEPTH, &radar)
            .end("radar_depth"),
    )?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 2);
    let range = DepthNormalization::from_file(&models().join("depth_normalization.json")).unwrap();
    let model = |name: &str| {
        gradeflow_onnx::ModelFile::read(&models().join(name))
            .unwrap()
            .into_model(&Backend::Tract)
            .unwrap()
    };
    let normalised: Vec<f32> = radar.iter().map(|&d| range.normalize(d)).collect();
    let latent = model("vae_encoder.onnx")
        .run(&[&normalised])
        .unwrap()
        .swap_remove(0);
    let decoded: Vec<f32> = model("vae_decoder.onnx").run(&[&latent]).unwrap()[0]
        .iter()
        .map(|&x| range.denormalize(x))
        .collect();
    for frame in out.iter() {
        assert_eq!(frame.as_slice::<f32>()?, decoded);
    }
    let mut eight =
        DepthDiffusion::load(&ModelFiles::in_dir(&models()), 8, 1, &Backend::Tract).unwrap();
    assert_ne!(
        decoded,
        refined(&mut eight, &radar, None, 5, 3),
        "the U-Net is skipped"
    );
    let mut zero =
        DepthDiffusion::load(&ModelFiles::in_dir(&models()), 0, 1, &Backend::Tract).unwrap();
    assert!(zero.timesteps().is_empty());
    let mut sink = vec![0.0; H * W];
    let g = vec![0.0; guidance_len() as usize];
    assert!(
        zero.refine(&radar, Some(&g), 0, &mut sink).is_err(),
        "guidance at 0 steps"
    );
    Ok(())
}

fn node(radar: &[u64]) -> NodeTest {
    depth_only(NodeTest::new(contract()).graph_dir(root()).input(
        "radar_depth",
        DType::F32,
        fixed(radar),
    ))
}

#[test]
fn params_and_ports_that_do_not_fit_the_models_are_refused_naming_the_key() {
    let steps = refused(node(&DEPTH).param("steps", 2000));
    assert!(
        steps.contains("param \"steps\"") && steps.contains("1000"),
        "{steps}"
    );
    // 0 steps decode without the U-Net: guidance would be ignored, so it is refused.
    let zero = refused(node(&DEPTH).param("steps", 0).input(
        "guidance",
        DType::F32,
        fixed(&[guidance_len()]),
    ));
    assert!(
        zero.contains("param \"steps\"") && zero.contains("disconnect"),
        "{zero}"
    );
    // Another model directory's files: the encoder's input does not fit.
    let dir = tempfile::tempdir().unwrap();
    for f in std::fs::read_dir(models()).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, dir.path().join(f.file_name().unwrap())).unwrap();
        }
    }
    std::fs::copy(
        models().join("vae_decoder.onnx"),
        dir.path().join("vae_encoder.onnx"),
    )
    .unwrap();
    let swapped = refused(node(&DEPTH).param("models", dir.path().to_str().unwrap()));
    assert!(
        swapped.contains("param \"models\"") && swapped.contains("vae_encoder.onnx"),
        "{swapped}"
    );
    let radar = refused(node(&[64, 64]));
    assert!(
        radar.contains("inputs.radar_depth") && radar.contains("[128, 256]"),
        "{radar}"
    );
    let guidance = refused(node(&DEPTH).input("guidance", DType::F32, fixed(&[100])));
    assert!(
        guidance.contains("inputs.guidance") && guidance.contains(&guidance_len().to_string()),
        "{guidance}"
    );
}
