//! The parity tensors the PyTorch export writes next to the shipped models
//! (`models/<set>/parity/<model>/{in,out}.<tensor>.npy`, see its README): the inputs a check
//! or a benchmark feeds, and PyTorch's outputs for them.

use crate::{Model, OnnxError};
use std::path::Path;

/// A float32 `.npy` file's values.
pub fn read_npy(path: &Path) -> Result<Vec<f32>, OnnxError> {
    let fail = |message: String| OnnxError {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| fail(e.to_string()))?;
    npy.into_vec::<f32>().map_err(|e| fail(e.to_string()))
}

/// The inputs of `model` from `dir/in.<name>.npy`, in the model's input order.
pub fn read_inputs(model: &Model, dir: &Path) -> Result<Vec<Vec<f32>>, OnnxError> {
    model
        .inputs()
        .iter()
        .map(|spec| {
            let path = dir.join(format!("in.{}.npy", spec.name));
            let v = read_npy(&path)?;
            if v.len() != spec.len() {
                return Err(OnnxError {
                    path,
                    message: format!(
                        "{} values, the model's input {spec} needs {}",
                        v.len(),
                        spec.len()
                    ),
                });
            }
            Ok(v)
        })
        .collect()
}
