//! `gradeflow-passthrough`: republishes its input unchanged (one copy into the output's
//! shared-memory sample), optionally after a delay that stands in for processing time.
//!
//! The body is [`run`] and the contract [`contract`], so the node is tested in process
//! (`tests/in_process.rs`, through `gradeflow_core::testing`); `main` only runs them.

#![warn(missing_docs)]

use gradeflow_core::prelude::*;
use std::time::Duration;

/// The node's params.
#[derive(Params)]
pub struct PassthroughParams {
    /// simulated processing time per frame
    // At most an hour, so the delay always fits a Duration.
    #[param(default = 0.0, min = 0.0, max = 3_600_000.0)]
    pub delay_ms: f64,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new("gradeflow-passthrough", "republishes its input unchanged")
        .params::<PassthroughParams>()
        .input(PortContract::new("in"))
        .output(PortContract::new("out").same_as("in"))
}

/// Republish every frame of `in` on `out` until `in` ends.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let p: PassthroughParams = ctx.params()?;
    let delay = Duration::from_secs_f64(p.delay_ms / 1e3);
    let out = ctx.output("out")?;
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        let x = set.get("in")?;
        if !delay.is_zero() && !ctx.sleep(delay) {
            break;
        }
        out.publish(set.meta(), x.shape(), |buf| buf.copy_from_slice(x.bytes()))?;
    }
    Ok(())
}
