//! `gradeflow-radar-depth`: GRADE Stage 1. The `fft` node's spectrum in, coarse metric depth
//! (float32 metres, REP 118) out, through any ONNX model with the contract of
//! `docs/models.md` (`spectrum` `[1, …spectrum shape]` → `depth` `[1, 1, H, W]`).
//!
//! The node is its [`contract`], its validation hook [`validate`] (what `gradeflow check`
//! asks and the start runs) and its body [`run`], which takes what the hook checked; `main`
//! only hands them to `run_node_validated`, and `tests/in_process.rs` runs them in process
//! through `gradeflow_core::testing`.

#![warn(missing_docs)]

use gradeflow_core::prelude::*;
use gradeflow_onnx::{Backend, BackendParams, ModelFile, depth_per_frame};
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct RadarDepthParams {
    /// ONNX model: `spectrum` [1, D, E, A, R, 2] → `depth` [1, 1, H, W] in metres
    #[param(path, default = "models/grade-sim/radar_depth.onnx")]
    pub model: PathBuf,
    /// The runtime the model runs on (`backend`, …).
    #[param(flatten)]
    pub runtime: BackendParams,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-radar-depth",
        "4D radar spectrum → coarse metric depth (GRADE Stage 1, ONNX)",
    )
    .params::<RadarDepthParams>()
    .input(PortContract::new("spectrum").dtype(DType::F32))
    .output(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    )
}

/// The `model` param's file, read and checked against the contract and the graph's ports,
/// with the `[H, W]` of the depth it makes and the backend to run it on. Not yet optimised:
/// checking is all `gradeflow check` needs.
pub struct CheckedModel {
    file: ModelFile,
    shape: Vec<u64>,
    backend: Backend,
}

/// Read the `model` param's file and check it against the contract and the graph's
/// ports, and find the backend; refusals name the key at fault (`params.model`,
/// `params.onnxruntime_library`, `inputs.spectrum`, `outputs.depth`).
pub fn validate(entry: &NodeEntry) -> Result<CheckedModel, Refusal> {
    let p: RadarDepthParams = entry.params()?;
    let file = ModelFile::read(&p.model).map_err(|e| e.refusal("model"))?;
    let input = file
        .expect_input("spectrum", &[Some(1), None, None, None, None, Some(2)])
        .map_err(|e| e.refusal("model"))?;
    let output = file
        .expect_output("depth", &[Some(1), Some(1), None, None])
        .map_err(|e| e.refusal("model"))?;
    entry.expect_input_shape("spectrum", &input.shape[1..])?;
    entry.expect_output_shape("depth", &output.shape[2..])?;
    let shape = output.shape[2..].iter().map(|&d| d as u64).collect();
    let backend = p.runtime.resolve()?;
    Ok(CheckedModel {
        file,
        shape,
        backend,
    })
}

/// Optimise the checked model, then turn every spectrum into depth until `spectrum` ends.
/// A frame whose depth is not finite everywhere is published flagged `DEGRADED`.
pub fn run(ctx: &mut NodeContext, model: CheckedModel) -> Result<()> {
    let engine = model.file.into_model(&model.backend)?;
    depth_per_frame(ctx, engine, "spectrum", &model.shape)
}
