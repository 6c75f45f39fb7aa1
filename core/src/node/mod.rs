//! The node SDK: what a node author writes against.
//!
//! ```no_run
//! use gradeflow_core::prelude::*;
//!
//! fn main() -> std::process::ExitCode {
//!     let contract = Contract::new("scale", "multiplies an f32 tensor")
//!         .param(ParamContract::float("factor").default(2.0))
//!         .input(PortContract::new("in").dtype(DType::F32))
//!         .output(PortContract::new("out").same_as("in"));
//!     run_node(contract, |ctx| {
//!         let factor: f32 = ctx.param("factor")?;
//!         let out = ctx.output("out")?;
//!         let mut inputs = ctx.inputs()?;
//!         while let Some(set) = inputs.recv()? {
//!             let x = set.get("in")?;
//!             let src = x.as_slice::<f32>()?;
//!             out.publish_typed::<f32>(set.meta(), x.shape(), |dst| {
//!                 for (d, s) in dst.iter_mut().zip(src) { *d = s * factor; }
//!             })?;
//!         }
//!         Ok(())
//!     })
//! }
//! ```
//!
//! A node is started by the supervisor, or by hand for debugging:
//! `my-node --graph graph.toml --node scale`. The same body runs inside a test process,
//! fed frames and with its outputs captured, through [`crate::testing`].
//!
//! One file per concept:
//! - `context.rs`: [`NodeContext`], [`run_node`] and how a node exits.
//! - `inputs.rs`: [`Inputs`], receiving and aligning frames; `input_set.rs`: the
//!   [`InputSet`] of [`Received`] tensors it delivers.
//! - `outputs.rs`: [`Output`], publishing frames, and the [`Loan`] of a sample written in place.
//! - `consumer.rs` and `producer.rs`: the two halves of the shared-memory handshake (hello,
//!   connected, end-of-stream acknowledgement) and the iceoryx2 ports behind them.
//! - `in_process.rs`: the queues that stand in for shared memory in [`crate::testing`].
//! - `pacing.rs`: [`Pacer`] and [`ReplayClock`] for sources, and where a restart resumes.
//! - `accounting.rs`: the statistics and counters every port reports into.
//! - [`env`](mod@env) and `stop.rs`: what the supervisor tells a node, and how it is stopped.

#![warn(missing_docs)]

mod accounting;
mod consumer;
mod context;
pub mod env;
mod in_process;
mod input_set;
mod inputs;
mod meta;
mod outputs;
mod pacing;
mod producer;
mod stop;

pub(crate) use context::print_answer;
pub use context::{NodeContext, run_node, run_node_with_args};
pub use input_set::{InputSet, Received};
pub use inputs::{InputEvent, Inputs};
pub use meta::FrameMeta;
pub use outputs::{Loan, Output};
pub use pacing::{Pacer, ReplayClock};
pub use stop::stop_requested;

pub(crate) use in_process::{AlignedBytes, Capture, FedFrame, InProcess};
