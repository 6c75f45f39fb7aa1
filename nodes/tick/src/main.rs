//! `gradeflow-tick`: a clock source. Publishes the frame counter as a `u64[1]` tensor at
//! `rate_hz`, so graphs can be driven without sensors.

use gradeflow_core::prelude::*;
use std::process::ExitCode;

#[derive(Params)]
struct TickParams {
    /// ticks per second
    #[param(default = 10.0, min = 0.0)]
    rate_hz: f64,
}

fn main() -> ExitCode {
    let contract = Contract::new(
        "gradeflow-tick",
        "publishes the frame counter at a fixed rate",
    )
    .params::<TickParams>()
    .output(
        PortContract::new("tick")
            .dtype(DType::U64)
            .shape(vec![Dim::Fixed(1)]),
    );
    run_node(contract, |ctx| {
        let p: TickParams = ctx.params()?;
        let out = ctx.output("tick")?;
        let mut pacer = ctx.pacer(p.rate_hz);
        while let Some(meta) = ctx.next_frame(&mut pacer) {
            out.publish_slice(meta, &[1], &[meta.frame_id])?;
        }
        Ok(())
    })
}
