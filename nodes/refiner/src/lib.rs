//! `gradeflow-refiner`: the control that isolates what GRADE's diffusion stage adds. Stage 1's
//! coarse depth in, refined depth out, in one pass of a CNN trained as long, on the same
//! frames, and with about the compute of the diffusion stack (`tools/train/train_refiner.py`):
//! `radar_depth` `[1, 1, H, W]` metres → `depth` `[1, 1, H, W]` metres, any normalisation
//! inside the model (`docs/models.md`).
//!
//! The node is its [`contract`], its validation hook [`validate`] and its body [`run`], as
//! `gradeflow-radar-depth` is.

#![warn(missing_docs)]

use gradeflow_core::prelude::*;
use gradeflow_onnx::{Backend, BackendParams, ModelFile, depth_per_frame};
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct RefinerParams {
    /// ONNX model: `radar_depth` [1, 1, H, W] → `depth` [1, 1, H, W], both in metres
    #[param(path, default = "models/grade-sim/refiner.onnx")]
    pub model: PathBuf,
    /// The runtime the model runs on (`backend`, …).
    #[param(flatten)]
    pub runtime: BackendParams,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    let hw = || vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())];
    Contract::new(
        "gradeflow-refiner",
        "Stage-1 depth → refined metric depth in one CNN pass (the diffusion stage's control, ONNX)",
    )
    .params::<RefinerParams>()
    .input(PortContract::new("radar_depth").dtype(DType::F32).shape(hw()))
    .output(PortContract::new("depth").dtype(DType::F32).shape(hw()))
}

/// The model, read and checked, with the `[H, W]` it refines and the backend to run it on.
pub struct CheckedModel {
    file: ModelFile,
    shape: [u64; 2],
    backend: Backend,
}

/// Read the `model` param's file and check it against the contract and the graph's ports;
/// refusals name the key at fault (`params.model`, `inputs.radar_depth`, `outputs.depth`).
pub fn validate(entry: &NodeEntry) -> Result<CheckedModel, Refusal> {
    let p: RefinerParams = entry.params()?;
    let file = ModelFile::read(&p.model).map_err(|e| e.refusal("model"))?;
    let input = file
        .expect_input("radar_depth", &[Some(1), Some(1), None, None])
        .map_err(|e| e.refusal("model"))?;
    let (h, w) = (input.shape[2], input.shape[3]);
    file.expect_output("depth", &[Some(1), Some(1), Some(h), Some(w)])
        .map_err(|e| e.refusal("model"))?;
    entry.expect_input_shape("radar_depth", &[h, w])?;
    entry.expect_output_shape("depth", &[h, w])?;
    Ok(CheckedModel {
        file,
        shape: [h as u64, w as u64],
        backend: p.runtime.resolve()?,
    })
}

/// Optimise the checked model, then refine every radar depth until `radar_depth` ends. A
/// frame whose refined depth is not finite everywhere is published flagged `DEGRADED`.
pub fn run(ctx: &mut NodeContext, model: CheckedModel) -> Result<()> {
    let engine = model.file.into_model(&model.backend)?;
    depth_per_frame(ctx, engine, "radar_depth", &model.shape)
}
