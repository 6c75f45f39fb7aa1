//! The camera image as the learned models take it.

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

use gradeflow_core::prelude::*;
use gradeflow_onnx::ModelFile;
use std::path::Path;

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
