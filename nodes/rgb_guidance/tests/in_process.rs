//! Both nodes' bodies in this process, fed camera images through
//! `gradeflow_core::testing`, on the shipped models and their PyTorch parity tensors
//! (`models/grade-sim/parity`).

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed, refusal};
use gradeflow_onnx::parity::read_npy;
use gradeflow_onnx::{Backend, Model};
use gradeflow_rgb_guidance::{depth, guidance};
use std::path::{Path, PathBuf};

const H: usize = 128;
const W: usize = 256;
const IMAGE: [u64; 3] = [H as u64, W as u64, 3];
/// The values of the residuals the shipped (v4) model makes: `guidance_mid` [1, 32, 4, 8]
/// (1,024), `guidance_up2` [1, 24, 8, 16] (3,072) and `guidance_up1` [1, 16, 16, 32] (8,192).
const K: u64 = 12288;

/// The repository root: the graph directory the default `model` paths are relative to.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn models(file: &str) -> PathBuf {
    root().join("models/grade-sim").join(file)
}

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 3_000 + frame_id,
        flags: flags::DEGRADED,
    }
}

/// The parity image of `model` (float `[3, H, W]` in [0, 1]) as the camera sends it:
/// `u8 [H, W, 3]`, rounded.
fn camera_image(model: &str) -> Vec<u8> {
    let chw = read_npy(&models("parity").join(model).join("in.rgb.npy")).unwrap();
    assert_eq!(chw.len(), 3 * H * W);
    let mut hwc = vec![0u8; 3 * H * W];
    for c in 0..3 {
        for i in 0..H * W {
            hwc[3 * i + c] = (chw[c * H * W + i] * 255.0).round() as u8;
        }
    }
    hwc
}

/// What the model gives for `image` run directly: its planes scaled to [0, 1] here, not
/// by the node's conversion.
fn direct(model: &str, image: &[u8]) -> Vec<Vec<f32>> {
    let mut planes = vec![0f32; 3 * H * W];
    for (i, px) in image.chunks_exact(3).enumerate() {
        for c in 0..3 {
            planes[c * H * W + i] = f32::from(px[c]) / 255.0;
        }
    }
    let mut m = Model::load(&models(model), &Backend::Tract).unwrap();
    m.run(&[&planes]).unwrap()
}

/// max |a − b| / max |b|, the measure the export checked onnxruntime with.
fn relative_error(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
        / scale
}

fn start_guidance(test: NodeTest) -> Result<Run> {
    test.run_validated(guidance::validate, guidance::run)
}

fn start_depth(test: NodeTest) -> Result<Run> {
    test.run_validated(depth::validate, depth::run)
}

/// A node of `contract` wired as in `graph.toml`: the camera's image in.
fn node(contract: Contract) -> NodeTest {
    NodeTest::new(contract)
        .graph_dir(root())
        .input("rgb", DType::U8, fixed(&IMAGE))
}

#[test]
fn guidance_packs_the_models_residuals_in_its_output_order() -> Result<()> {
    let image = camera_image("rgb_guidance");
    let blank = vec![0u8; 3 * H * W];
    let ran = start_guidance(
        node(guidance::contract())
            .output("features", DType::F32, fixed(&[K]))
            .feed_slice("rgb", meta(5), &IMAGE, &image)
            .feed_slice("rgb", meta(6), &IMAGE, &blank)
            .end("rgb"),
    )?;
    let out = ran.frames("features")?;
    assert_eq!(out.len(), 2);
    for (frame, (img, id)) in out.iter().zip([(&image, 5), (&blank, 6)]) {
        assert_eq!(frame.meta(), meta(id));
        assert_eq!(frame.shape(), [K]);
        let want: Vec<f32> = direct("rgb_guidance.onnx", img).concat();
        assert_eq!(frame.as_slice::<f32>()?, want.as_slice(), "frame {id}");
    }
    assert!(ran.ended("features")?);

    // Against PyTorch on the unrounded image: each residual in its place, up to what
    // rounding the image to 8 bits (at most 1/510 per pixel) moves it.
    let got = out[0].as_slice::<f32>()?;
    let mut offset = 0;
    for spec in Model::load(&models("rgb_guidance.onnx"), &Backend::Tract)
        .unwrap()
        .outputs()
    {
        let name = &spec.name;
        let want =
            read_npy(&models("parity/rgb_guidance").join(format!("out.{name}.npy"))).unwrap();
        let err = relative_error(&got[offset..offset + want.len()], &want);
        eprintln!("{name}: max |node − torch| / max |torch| = {err}");
        assert!(
            err <= 2e-2,
            "{name}: max |node − torch| / max |torch| = {err}"
        );
        offset += want.len();
    }
    assert_eq!(offset as u64, K);
    Ok(())
}

#[test]
fn depth_is_the_models_in_metres_with_the_frames_metadata() -> Result<()> {
    let image = camera_image("rgb_depth");
    let ran = start_depth(
        node(depth::contract())
            .output("depth", DType::F32, fixed(&[H as u64, W as u64]))
            .feed_slice("rgb", meta(9), &IMAGE, &image)
            .end("rgb"),
    )?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].meta(), meta(9));
    assert_eq!(out[0].shape(), [H as u64, W as u64]);
    let got = out[0].as_slice::<f32>()?;
    assert_eq!(got, direct("rgb_depth.onnx", &image)[0].as_slice());
    let torch = read_npy(&models("parity/rgb_depth/out.depth.npy")).unwrap();
    let err = relative_error(got, &torch);
    eprintln!("depth: max |node − torch| / max |torch| = {err}");
    assert!(err <= 2e-2, "max |node − torch| / max |torch| = {err}");
    assert!(ran.ended("depth")?);
    Ok(())
}

#[test]
fn models_and_ports_that_do_not_fit_are_refused_naming_the_key() {
    let features = |k: u64| {
        node(guidance::contract())
            .output("features", DType::F32, fixed(&[k]))
            .end("rgb")
    };
    let packed = refusal(start_guidance(features(100)));
    assert!(
        packed.contains("outputs.features") && packed.contains(&K.to_string()),
        "{packed}"
    );
    // The depth model has an output that is no residual.
    let not_guidance = refusal(start_guidance(
        features(K).param("model", "models/grade-sim/rgb_depth.onnx"),
    ));
    assert!(
        not_guidance.contains("param \"model\"") && not_guidance.contains("guidance_"),
        "{not_guidance}"
    );
    // The camera must send the model's image size.
    let small = refusal(start_guidance(
        NodeTest::new(guidance::contract())
            .graph_dir(root())
            .input("rgb", DType::U8, fixed(&[64, 64, 3]))
            .output("features", DType::F32, fixed(&[K]))
            .end("rgb"),
    ));
    assert!(
        small.contains("inputs.rgb") && small.contains("[128, 256, 3]"),
        "{small}"
    );

    let depth_node = |hw: [u64; 2]| {
        node(depth::contract())
            .output("depth", DType::F32, fixed(&hw))
            .end("rgb")
    };
    let shape = refusal(start_depth(depth_node([64, 64])));
    assert!(
        shape.contains("outputs.depth") && shape.contains("[128, 256]"),
        "{shape}"
    );
    // The guidance model makes no `depth`.
    let no_depth = refusal(start_depth(
        depth_node([128, 256]).param("model", "models/grade-sim/rgb_guidance.onnx"),
    ));
    assert!(
        no_depth.contains("param \"model\"") && no_depth.contains("depth"),
        "{no_depth}"
    );
}
