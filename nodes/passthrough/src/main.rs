//! `gradeflow-passthrough`: republishes its input unchanged (one copy into the output's
//! shared-memory sample), optionally after a delay that stands in for processing time.

use gradeflow_core::prelude::*;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Params)]
struct PassthroughParams {
    /// simulated processing time per frame
    // At most an hour, so the delay always fits a Duration.
    #[param(default = 0.0, min = 0.0, max = 3_600_000.0)]
    delay_ms: f64,
}

fn main() -> ExitCode {
    let contract = Contract::new("gradeflow-passthrough", "republishes its input unchanged")
        .params::<PassthroughParams>()
        .input(PortContract::new("in"))
        .output(PortContract::new("out").same_as("in"));
    run_node(contract, |ctx| {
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
    })
}
