//! `depth-ema`: a gradeflow node outside the gradeflow workspace. It smooths an f32
//! [H, W] depth image over time (an exponential moving average per pixel) and publishes the
//! result, holding pixels without a radar return (NaN) for a few frames. See README.md.

mod ema;

use ema::Ema;
use gradeflow_core::prelude::*;
use std::process::ExitCode;

/// The node's params, declared once: the contract's entries (name, kind, default, range,
/// help from the doc comment) come from the fields, and `ctx.params()` reads them.
#[derive(Params)]
struct EmaParams {
    /// weight of the newest frame, in (0, 1]; 1 passes frames through
    #[param(default = 0.3, above = 0.0, max = 1.0)]
    alpha: f32,
    /// frames a pixel without a return keeps its estimate before it is NaN
    #[param(default = 5, min = 0)]
    hold_frames: u32,
}

fn main() -> ExitCode {
    // The contract is what `depth-ema --contract` prints and what `gradeflow check` checks
    // the graph entry against: ports, dtypes, shapes and params with their ranges.
    let contract = Contract::new(
        "depth-ema",
        "temporal moving average of an f32 depth image; NaN pixels hold their last estimate",
    )
    .params::<EmaParams>()
    .input(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    )
    .output(PortContract::new("smoothed").same_as("depth"));

    // `run_node` answers `--contract`, reads `--graph/--node` (or the supervisor's
    // environment), checks the graph entry against the contract, runs the body, sends
    // end of stream when it returns Ok, and turns an error into the exit status.
    run_node(contract, |ctx| {
        let EmaParams { alpha, hold_frames } = ctx.params()?;
        let out = ctx.output("smoothed")?;
        let mut filter: Option<Ema> = None;
        let mut inputs = ctx.inputs()?;
        // `None` once the producer has sent end of stream, or on SIGINT/SIGTERM.
        while let Some(set) = inputs.recv()? {
            let depth = set.get("depth")?;
            let frame = depth.as_slice::<f32>()?; // in place in shared memory, no copy
            // The input's shape is symbolic: a producer declaring another size gets a
            // filter of its own size rather than a mismatch.
            let ema = match &mut filter {
                Some(ema) if ema.pixels() == frame.len() => ema,
                _ => filter.insert(Ema::new(frame.len(), alpha, hold_frames)),
            };
            // Written in place into the output's shared-memory sample; `set.meta()` carries
            // the frame id, acquisition time and flags downstream.
            out.publish_typed::<f32>(set.meta(), depth.shape(), |dst| ema.update(frame, dst))?;
        }
        Ok(())
    })
}
