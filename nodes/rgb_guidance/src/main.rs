//! `gradeflow-rgb-guidance`: GRADE's visual branch. The camera image (clear, smoky or blank)
//! through a ControlNet-style pixel-space encoder whose zero-initialised output convolutions
//! give the residuals the diffusion U-Net adds to its mid and decoder blocks. It runs once per
//! frame, in parallel with the radar path. The residuals are published as one flat tensor
//! (the model's `guidance_*` outputs concatenated in order; `docs/models.md`).

use gradeflow_core::prelude::*;
use gradeflow_onnx::ModelFile;
use gradeflow_rgb_guidance::{read_rgb_model, rgb_to_chw};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Params)]
struct RgbGuidanceParams {
    /// ONNX model: `rgb` [1, 3, H, W] in [0, 1] → `guidance_*` tensors
    #[param(path, default = "models/grade-sim/rgb_guidance.onnx")]
    model: PathBuf,
}

/// The model checked against the contract, with its image size and the values `K` of the
/// packed `features`, whose parts it declares so that `gradeflow check` and the diffusion
/// node can compare them with the U-Net's guidance inputs.
fn read_guidance_model(entry: &NodeEntry) -> Result<(ModelFile, [usize; 2], usize), Refusal> {
    let p: RgbGuidanceParams = entry.params()?;
    let (model, size) = read_rgb_model(entry, &p.model)?;
    if let Some(bad) = model
        .outputs()
        .iter()
        .find(|o| !o.name.starts_with("guidance_"))
    {
        return Err(model
            .error(format!("output {bad} is not a `guidance_*` tensor"))
            .refusal("model"));
    }
    let k: usize = model.outputs().iter().map(|o| o.len()).sum();
    entry.expect_output_shape("features", &[k])?;
    entry.packs_output("features", model.outputs().iter().map(Part::from).collect());
    Ok((model, size, k))
}

fn main() -> ExitCode {
    let contract = Contract::new(
        "gradeflow-rgb-guidance",
        "RGB → ControlNet-style guidance residuals for the diffusion U-Net (ONNX)",
    )
    .params::<RgbGuidanceParams>()
    .input(PortContract::new("rgb").dtype(DType::U8).shape(vec![
        Dim::Symbol("H".into()),
        Dim::Symbol("W".into()),
        Dim::Fixed(3),
    ]))
    .output(
        PortContract::new("features")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("K".into())]),
    );
    run_node_validated(contract, read_guidance_model, |ctx, (model, [h, w], k)| {
        let mut model = model.into_model()?;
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
    })
}
