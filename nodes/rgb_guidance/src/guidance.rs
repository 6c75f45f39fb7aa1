//! `gradeflow-rgb-guidance`: GRADE's visual branch. The camera image (clear, smoky or blank)
//! through a ControlNet-style pixel-space encoder whose zero-initialised output convolutions
//! give the residuals the diffusion U-Net adds to its mid and decoder blocks. It runs once per
//! frame, in parallel with the radar path. The residuals are published as one flat tensor
//! (the model's `guidance_*` outputs concatenated in order; `docs/models.md`).

use crate::{read_rgb_model, rgb_input, rgb_to_chw};
use gradeflow_core::prelude::*;
use gradeflow_onnx::{Backend, BackendParams, ModelFile};
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct RgbGuidanceParams {
    /// ONNX model: `rgb` [1, 3, H, W] in [0, 1] → `guidance_*` tensors
    #[param(path, default = "models/grade-sim/rgb_guidance.onnx")]
    pub model: PathBuf,
    /// The runtime the model runs on (`backend`, …).
    #[param(flatten)]
    pub runtime: BackendParams,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-rgb-guidance",
        "RGB → ControlNet-style guidance residuals for the diffusion U-Net (ONNX)",
    )
    .params::<RgbGuidanceParams>()
    .input(rgb_input())
    .output(
        PortContract::new("features")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("K".into())]),
    )
}

/// The model, read and checked, with its image size `[H, W]`, the values `K` of the
/// packed `features` and the backend to run it on.
pub struct CheckedModel {
    file: ModelFile,
    size: [usize; 2],
    k: usize,
    backend: Backend,
}

/// Read the model and check it against the contract, with its image size and the values
/// `K` of the packed `features`, whose parts it declares so that `gradeflow check` and the
/// diffusion node can compare them with the U-Net's guidance inputs.
pub fn validate(entry: &NodeEntry) -> Result<CheckedModel, Refusal> {
    let p: RgbGuidanceParams = entry.params()?;
    let (file, size) = read_rgb_model(entry, &p.model)?;
    if let Some(bad) = file
        .outputs()
        .iter()
        .find(|o| !o.name.starts_with("guidance_"))
    {
        return Err(file
            .error(format!("output {bad} is not a `guidance_*` tensor"))
            .refusal("model"));
    }
    let k: usize = file.outputs().iter().map(|o| o.len()).sum();
    entry.expect_output_shape("features", &[k])?;
    entry.packs_output("features", file.outputs().iter().map(Part::from).collect());
    let backend = p.runtime.resolve()?;
    Ok(CheckedModel {
        file,
        size,
        k,
        backend,
    })
}

/// Optimise the checked model, then publish every image's residuals, packed in the model's
/// output order, until `rgb` ends.
pub fn run(ctx: &mut NodeContext, model: CheckedModel) -> Result<()> {
    let CheckedModel {
        file,
        size: [h, w],
        k,
        backend,
    } = model;
    let mut model = file.into_model(&backend)?;
    let out = ctx.output("features")?;
    let mut inputs = ctx.inputs()?;
    let mut chw = vec![0.0f32; 3 * h * w];
    while let Some(set) = inputs.recv()? {
        let rgb = set.get("rgb")?;
        rgb_to_chw(rgb.as_slice::<u8>()?, &mut chw);
        let features = model.run(&[&chw])?;
        out.publish_typed::<f32>(set.meta(), &[k as u64], |dst| {
            let mut offset = 0;
            for f in &features {
                dst[offset..offset + f.len()].copy_from_slice(f);
                offset += f.len();
            }
        })?;
    }
    Ok(())
}
