//! The node's `lpips` param: the network `--validate` reads and checks, then runs on every
//! frame. Built without the `lpips` feature, no network can be configured (a non-empty
//! param is refused) and nothing links the ONNX runtime; both builds offer the same types,
//! so the node's body has no feature switches.

use crate::MetricsConfig;
use gradeflow_core::prelude::*;
use std::path::Path;

/// The network as `--validate` leaves it: read and checked, not yet optimised.
#[cfg(feature = "lpips")]
pub struct Checked(crate::lpips::Lpips<gradeflow_onnx::ModelFile>);

/// The network, ready to score frames.
#[cfg(feature = "lpips")]
pub struct Runner(crate::lpips::Lpips);

#[cfg(feature = "lpips")]
impl Checked {
    /// Read the network the `lpips` param names.
    pub fn read(path: &Path) -> Result<Checked, Refusal> {
        crate::lpips::Lpips::read(path)
            .map(Checked)
            .map_err(|e| e.refusal("lpips"))
    }

    /// Optimise the network for running.
    pub fn into_runner(self) -> Result<Runner, Error> {
        Ok(Runner(self.0.into_runnable()?))
    }
}

#[cfg(feature = "lpips")]
impl Runner {
    /// LPIPS of prediction `pred` against ground truth `gt`, both `size`, normalised as SSIM
    /// is; `None` for a frame of another size than the network's.
    pub fn score(
        &mut self,
        pred: &[f32],
        gt: &[f32],
        size: [usize; 2],
        config: &MetricsConfig,
    ) -> Result<Option<f64>, Error> {
        if self.0.size() != size {
            return Ok(None);
        }
        let norm = |d: f32, g: f32| {
            if g.is_finite() && g > 0.0 {
                let d = if d.is_finite() { d } else { config.max_depth_m };
                (d / config.max_depth_m).clamp(0.0, 1.0) as f64
            } else {
                1.0
            }
        };
        let p: Vec<f64> = pred.iter().zip(gt).map(|(&p, &g)| norm(p, g)).collect();
        let g: Vec<f64> = gt.iter().map(|&g| norm(g, g)).collect();
        Ok(Some(self.0.distance(&p, &g)?))
    }
}

/// Without the feature there is never a network: the types have no values.
#[cfg(not(feature = "lpips"))]
pub enum Checked {}

#[cfg(not(feature = "lpips"))]
pub enum Runner {}

#[cfg(not(feature = "lpips"))]
impl Checked {
    pub fn read(_: &Path) -> Result<Checked, Refusal> {
        Err(Refusal::param(
            "lpips",
            "this gradeflow-metrics is built without the `lpips` feature",
        ))
    }

    pub fn into_runner(self) -> Result<Runner, Error> {
        match self {}
    }
}

#[cfg(not(feature = "lpips"))]
impl Runner {
    pub fn score(
        &mut self,
        _: &[f32],
        _: &[f32],
        _: [usize; 2],
        _: &MetricsConfig,
    ) -> Result<Option<f64>, Error> {
        match *self {}
    }
}
