//! tract against PyTorch on every shipped model: the export's fixed inputs through our
//! runtime must reproduce PyTorch's outputs to 1e-4 of their largest magnitude.

use gradeflow_onnx::Model;
use gradeflow_onnx::parity::{read_inputs, read_npy};
use std::path::Path;

const MODELS: [&str; 6] = [
    "radar_depth",
    "rgb_guidance",
    "vae_encoder",
    "vae_decoder",
    "unet",
    "rgb_depth",
];

#[test]
fn tract_reproduces_pytorch_on_every_shipped_model() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/grade-sim");
    for name in MODELS {
        let mut model = Model::load(&root.join(format!("{name}.onnx"))).unwrap();
        let dir = root.join("parity").join(name);
        let inputs = read_inputs(&model, &dir).unwrap();
        let feed: Vec<&[f32]> = inputs.iter().map(Vec::as_slice).collect();
        let outputs = model.run(&feed).unwrap();
        assert_eq!(outputs.len(), model.outputs().len());
        for (spec, got) in model.outputs().iter().zip(&outputs) {
            let want = read_npy(&dir.join(format!("out.{}.npy", spec.name))).unwrap();
            assert_eq!(got.len(), want.len(), "{name}/{}", spec.name);
            let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
            let worst = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(
                worst / scale <= 1e-4,
                "{name}/{}: max |tract − torch| = {worst} ({} relative)",
                spec.name,
                worst / scale
            );
        }
    }
}

#[test]
fn a_model_that_breaks_the_contract_is_named_with_its_tensor() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/grade-sim");
    let model = Model::load(&root.join("vae_decoder.onnx")).unwrap();
    // The decoder where the encoder belongs: no `depth` input.
    let err = model
        .expect_input("depth", &[Some(1), Some(1), None, None])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("vae_decoder.onnx")
            && err.contains("no input `depth`")
            && err.contains("`latent`"),
        "{err}"
    );
    let err = model
        .expect_input("latent", &[Some(1), Some(8), None, None])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("input `latent` is [1, 4, 16, 32]") && err.contains("[1, 8, _, _]"),
        "{err}"
    );
    let missing = Model::load(&root.join("no-such.onnx"))
        .err()
        .unwrap()
        .to_string();
    assert!(missing.contains("no-such.onnx"), "{missing}");
}
