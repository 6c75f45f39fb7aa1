//! The depth output of a learned node whose contract promises dense depth.

use crate::Model;
use gradeflow_core::prelude::*;

/// Publishes a model's depth frame by frame. A frame that is not finite everywhere breaks the
/// contract: it is published flagged `DEGRADED` and counted, not hidden.
pub struct DenseDepthOutput {
    output: Output,
    shape: Vec<u64>,
    non_finite_frames: u64,
}

impl DenseDepthOutput {
    /// Depth frames of `shape` (`[H, W]`) on `output`.
    pub fn new(output: Output, shape: &[u64]) -> DenseDepthOutput {
        DenseDepthOutput {
            output,
            shape: shape.to_vec(),
            non_finite_frames: 0,
        }
    }

    /// Publish `depth`, the frame of `meta`.
    pub fn publish(&mut self, mut meta: FrameMeta, depth: &[f32]) -> Result<()> {
        if depth.iter().any(|d| !d.is_finite()) {
            self.non_finite_frames += 1;
            meta.flags |= flags::DEGRADED;
            tracing::warn!(
                "frame {}: the model returned non-finite depth ({} frames so far)",
                meta.frame_id,
                self.non_finite_frames
            );
        }
        self.output.publish_slice(meta, &self.shape, depth)
    }
}

/// The body of a node that maps one f32 input to depth: run `model` on every frame of
/// `input` until it ends, publishing `[H, W]` = `shape` depth on the `depth` output.
pub fn depth_per_frame(
    ctx: &mut NodeContext,
    mut model: Model,
    input: &str,
    shape: &[u64],
) -> Result<()> {
    let mut out = DenseDepthOutput::new(ctx.output("depth")?, shape);
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        let x = set.get(input)?;
        let depth = model.run(&[x.as_slice::<f32>()?])?.swap_remove(0);
        out.publish(set.meta(), &depth)?;
    }
    Ok(())
}
