//! `gradeflow-tick`: a clock source. Publishes the frame counter as a `u64[1]` tensor at
//! `rate_hz`, so graphs can be driven without sensors.
//!
//! The body is [`run`] and the contract [`contract`], so the node is tested in process
//! (`tests/in_process.rs`, through `gradeflow_core::testing`); `main` only runs them.

#![warn(missing_docs)]

use gradeflow_core::prelude::*;

/// The node's params.
#[derive(Params)]
pub struct TickParams {
    /// ticks per second
    #[param(default = 10.0, min = 0.0)]
    pub rate_hz: f64,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-tick",
        "publishes the frame counter at a fixed rate",
    )
    .params::<TickParams>()
    .output(
        PortContract::new("tick")
            .dtype(DType::U64)
            .shape(vec![Dim::Fixed(1)]),
    )
}

/// Publish the frame counter on `tick` at `rate_hz` until stopped or at the frame limit.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let p: TickParams = ctx.params()?;
    let out = ctx.output("tick")?;
    let mut pacer = ctx.pacer(p.rate_hz);
    while let Some(meta) = ctx.next_frame(&mut pacer) {
        out.publish_slice(meta, &[1], &[meta.frame_id])?;
    }
    Ok(())
}
