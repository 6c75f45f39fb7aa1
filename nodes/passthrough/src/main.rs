//! `gradeflow-passthrough`: republishes its input unchanged (one copy into the output's
//! shared-memory sample), optionally after a delay that stands in for processing time.

use gradeflow_core::prelude::*;
use std::process::ExitCode;
use std::time::Duration;

fn main() -> ExitCode {
    let contract = Contract::new("gradeflow-passthrough", "republishes its input unchanged")
        .param(
            ParamContract::float("delay_ms")
                .default(0.0)
                // At most an hour, so the delay always fits a Duration.
                .range(0.0, 3_600_000.0)
                .help("simulated processing time per frame"),
        )
        .input(PortContract::new("in"))
        .output(PortContract::new("out").same_as("in"));
    run_node(contract, |ctx| {
        let delay = Duration::from_secs_f64(ctx.param::<f64>("delay_ms")? / 1e3);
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
