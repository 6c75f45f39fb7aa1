//! `gradeflow-rgb-depth`: the RGB-only depth baseline (a small monocular model trained on
//! clear images, the stand-in for the paper's camera baselines): `rgb` `[1, 3, H, W]` in
//! [0, 1] → `depth` `[1, 1, H, W]` in metres.

use crate::{read_rgb_model, rgb_input, rgb_to_chw};
use gradeflow_core::prelude::*;
use gradeflow_onnx::{Backend, BackendParams, ModelFile};
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct RgbDepthParams {
    /// ONNX model: `rgb` [1, 3, H, W] in [0, 1] → `depth` [1, 1, H, W] in metres
    #[param(path, default = "models/grade-sim/rgb_depth.onnx")]
    pub model: PathBuf,
    /// The runtime the model runs on (`backend`, …).
    #[param(flatten)]
    pub runtime: BackendParams,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-rgb-depth",
        "RGB-only monocular metric depth baseline (ONNX)",
    )
    .params::<RgbDepthParams>()
    .input(rgb_input())
    .output(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    )
}

/// The model, read and checked, with its image size `[H, W]` and the backend to run it on.
pub struct CheckedModel {
    file: ModelFile,
    size: [usize; 2],
    backend: Backend,
}

/// Read the model and check it against the contract and the graph's ports.
pub fn validate(entry: &NodeEntry) -> Result<CheckedModel, Refusal> {
    let p: RgbDepthParams = entry.params()?;
    let (file, [h, w]) = read_rgb_model(entry, &p.model)?;
    file.expect_output("depth", &[Some(1), Some(1), Some(h), Some(w)])
        .map_err(|e| e.refusal("model"))?;
    entry.expect_output_shape("depth", &[h, w])?;
    Ok(CheckedModel {
        file,
        size: [h, w],
        backend: p.runtime.resolve()?,
    })
}

/// Optimise the checked model, then publish every image's depth until `rgb` ends.
pub fn run(ctx: &mut NodeContext, model: CheckedModel) -> Result<()> {
    let CheckedModel {
        file,
        size: [h, w],
        backend,
    } = model;
    let mut model = file.into_model(&backend)?;
    let out = ctx.output("depth")?;
    let mut inputs = ctx.inputs()?;
    let mut chw = vec![0.0f32; 3 * h * w];
    while let Some(set) = inputs.recv()? {
        rgb_to_chw(set.get("rgb")?.as_slice::<u8>()?, &mut chw);
        let depth = model.run(&[&chw])?.swap_remove(0);
        out.publish_slice(set.meta(), &[h as u64, w as u64], &depth)?;
    }
    Ok(())
}
