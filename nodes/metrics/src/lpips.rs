//! LPIPS (Zhang et al. 2018) through an ONNX export of the `lpips` package's model:
//! inputs `in0`, `in1` `[1, 3, H, W]` in [-1, 1] (the package's convention), output one
//! distance. Depth maps are normalised to [0, 1] by the metric range, scaled to [-1, 1] and
//! repeated over the three channels. With no network configured, LPIPS is absent from the
//! results — never estimated.

use gradeflow_onnx::{Backend, Model, ModelFile, OnnxError};
use std::path::Path;

/// The network, read and checked (`M` = [`ModelFile`], what `gradeflow check` asks) or
/// ready to run (`M` = [`Model`]).
pub struct Lpips<M = Model> {
    model: M,
    size: [usize; 2],
    in0_first: bool,
}

impl Lpips {
    /// Read, check and optimise the network.
    pub fn load(path: &Path) -> Result<Lpips, OnnxError> {
        Lpips::read(path)?.into_runnable()
    }
}

impl Lpips<ModelFile> {
    /// Read the network and check it against the contract, without optimising it.
    pub fn read(path: &Path) -> Result<Self, OnnxError> {
        let model = ModelFile::read(path)?;
        let in0 = model
            .expect_input("in0", &[Some(1), Some(3), None, None])?
            .clone();
        let exact: Vec<Option<usize>> = in0.shape.iter().map(|&d| Some(d)).collect();
        model.expect_input("in1", &exact)?;
        match model.outputs() {
            [out] if out.len() == 1 => {}
            outs => {
                return Err(model.error(format!(
                    "LPIPS must have one output with one value, it has {}",
                    outs.iter()
                        .map(|o| o.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
        }
        Ok(Lpips {
            in0_first: model.inputs()[0].name == "in0",
            size: [in0.shape[2], in0.shape[3]],
            model,
        })
    }

    /// Optimise the network to run (on tract: it scores offline-sized frames in the
    /// metrics node, not one of the learned nodes the backend params choose for).
    pub fn into_runnable(self) -> Result<Lpips, OnnxError> {
        Ok(Lpips {
            model: self.model.into_model(&Backend::Tract)?,
            size: self.size,
            in0_first: self.in0_first,
        })
    }
}

impl Lpips {
    /// `[H, W]` the network was exported for.
    pub fn size(&self) -> [usize; 2] {
        self.size
    }

    /// The distance between two `[H, W]` images already normalised to [0, 1].
    pub fn distance(&mut self, a: &[f64], b: &[f64]) -> Result<f64, OnnxError> {
        let planes = |x: &[f64]| -> Vec<f32> {
            let one: Vec<f32> = x.iter().map(|&v| (2.0 * v - 1.0) as f32).collect();
            [one.as_slice(), &one, &one].concat()
        };
        let (a, b) = (planes(a), planes(b));
        let feed: [&[f32]; 2] = if self.in0_first { [&a, &b] } else { [&b, &a] };
        Ok(self.model.run(&feed)?[0][0] as f64)
    }
}
