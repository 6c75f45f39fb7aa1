//! GRADE's RGB branch, as two nodes that take the camera image as the learned models do:
//! [`guidance`] (`gradeflow-rgb-guidance`, the ControlNet-style residuals for the diffusion
//! U-Net) and [`depth`] (`gradeflow-rgb-depth`, the RGB-only depth baseline).
//!
//! Each node module is its contract, its validation hook (what `gradeflow check` asks and
//! the start runs) and its body; the binaries only hand them to `run_node_validated`, and
//! `tests/in_process.rs` runs them in process through `gradeflow_core::testing`.

#![warn(missing_docs)]

pub mod depth;
pub mod guidance;

use gradeflow_core::prelude::*;
use gradeflow_onnx::ModelFile;
use std::path::Path;

/// An sRGB `[H, W, 3]` u8 image to float32 `[3, H, W]` in [0, 1] (the models' `rgb` input).
pub fn rgb_to_chw(rgb: &[u8], dst: &mut [f32]) {
    let pixels = rgb.len() / 3;
    assert_eq!(dst.len(), rgb.len());
    let (r, rest) = dst.split_at_mut(pixels);
    let (g, b) = rest.split_at_mut(pixels);
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        r[i] = px[0] as f32 / 255.0;
        g[i] = px[1] as f32 / 255.0;
        b[i] = px[2] as f32 / 255.0;
    }
}

/// The node's `model` param's file read, with the `[H, W]` of its `rgb` `[1, 3, H, W]`
/// input, checked against the camera image the graph connects.
pub fn read_rgb_model(entry: &NodeEntry, model: &Path) -> Result<(ModelFile, [usize; 2]), Refusal> {
    let file = ModelFile::read(model).map_err(|e| e.refusal("model"))?;
    let input = file
        .expect_input("rgb", &[Some(1), Some(3), None, None])
        .map_err(|e| e.refusal("model"))?;
    let size = [input.shape[2], input.shape[3]];
    entry.expect_input_shape("rgb", &[size[0], size[1], 3])?;
    Ok((file, size))
}

/// The `rgb` input both nodes take: a camera image, `u8 [H, W, 3]`.
fn rgb_input() -> PortContract {
    PortContract::new("rgb").dtype(DType::U8).shape(vec![
        Dim::Symbol("H".into()),
        Dim::Symbol("W".into()),
        Dim::Fixed(3),
    ])
}

#[cfg(test)]
mod tests {
    #[test]
    fn planes_are_split_and_scaled() {
        let rgb = [255u8, 0, 51, 0, 255, 102];
        let mut chw = [0.0f32; 6];
        super::rgb_to_chw(&rgb, &mut chw);
        assert_eq!(chw, [1.0, 0.0, 0.0, 1.0, 0.2, 0.4]);
    }
}
