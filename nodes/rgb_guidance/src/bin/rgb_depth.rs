//! `gradeflow-rgb-depth`: the RGB-only depth baseline (a small monocular model trained on
//! clear images, the stand-in for the paper's camera baselines): `rgb` `[1, 3, H, W]` in
//! [0, 1] → `depth` `[1, 1, H, W]` in metres.

use gradeflow_core::prelude::*;
use gradeflow_onnx::ModelFile;
use gradeflow_rgb_guidance::{read_rgb_model, rgb_to_chw};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Params)]
struct RgbDepthParams {
    /// ONNX model: `rgb` [1, 3, H, W] in [0, 1] → `depth` [1, 1, H, W] in metres
    #[param(path, default = "models/grade-sim/rgb_depth.onnx")]
    model: PathBuf,
}

/// The model checked against the contract and the graph's ports, with its image size.
fn read_depth_model(entry: &NodeEntry) -> Result<(ModelFile, [usize; 2]), Refusal> {
    let p: RgbDepthParams = entry.params()?;
    let (model, [h, w]) = read_rgb_model(entry, &p.model)?;
    model
        .expect_output("depth", &[Some(1), Some(1), Some(h), Some(w)])
        .map_err(|e| e.refusal("model"))?;
    entry.expect_output_shape("depth", &[h, w])?;
    Ok((model, [h, w]))
}

fn main() -> ExitCode {
    let contract = Contract::new(
        "gradeflow-rgb-depth",
        "RGB-only monocular metric depth baseline (ONNX)",
    )
    .params::<RgbDepthParams>()
    .input(PortContract::new("rgb").dtype(DType::U8).shape(vec![
        Dim::Symbol("H".into()),
        Dim::Symbol("W".into()),
        Dim::Fixed(3),
    ]))
    .output(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    );
    run_node_validated(contract, read_depth_model, |ctx, (model, [h, w])| {
        let mut model = model.into_model()?;
        let out = ctx.output("depth")?;
        let mut inputs = ctx.inputs()?;
        let mut chw = vec![0.0f32; 3 * h * w];
        while let Some(set) = inputs.recv()? {
            rgb_to_chw(set.get("rgb")?.as_slice::<u8>()?, &mut chw);
            let depth = model.run(&[&chw])?.swap_remove(0);
            out.publish_slice(set.meta(), &[h as u64, w as u64], &depth)?;
        }
        Ok(())
    })
}
