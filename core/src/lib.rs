//! gradeflow core: zero-copy tensor graphs over iceoryx2.
//!
//! - [`tensor`]: the tensor header every message carries.
//! - [`graph`]: `graph.toml` parsing, checking and DOT output.
//! - [`contract`]: what a node accepts and produces.
//! - [`transport`]: iceoryx2 services derived from the graph.
//! - [`node`]: the SDK node authors write against.
//! - [`params`]: a node's param struct, from which its contract's params are derived.
//! - [`testing`]: a node's body run inside a test process, fed frames, outputs captured.
//! - [`shape`]: fitting a shape against a declared one, the rule of every shape check.
//! - [`entry`]: a node's graph entry read without starting it, and its validation hook.
//! - [`supervisor`]: starts, watches and restarts node processes.
//! - [`counters`]: exact per-port frame accounting that survives a node's death.
//! - [`wire`]: the tensor message as bytes, for recordings and links between hosts.
//! - [`heap`]: a node process keeps the memory it frees for its next frame.

#![warn(missing_docs)]

pub mod align;
pub mod contract;
pub mod counters;
pub mod entry;
pub mod error;
pub mod graph;
pub mod heap;
pub mod logging;
pub mod node;
pub mod params;
pub mod shape;
pub mod stats;
pub mod supervisor;
pub mod tensor;
pub mod testing;
pub mod transport;
pub mod wire;

pub use error::{Error, Result};

// `#[derive(Params)]` names `::gradeflow_core`, in this crate's own tests too.
extern crate self as gradeflow_core;

/// What a node author needs.
pub mod prelude {
    pub use crate::contract::{Contract, ParamContract, Part, PortContract, Refusal};
    pub use crate::entry::{NodeEntry, run_node_validated};
    pub use crate::error::{Context, Error, ErrorKind, Result};
    pub use crate::graph::Dim;
    pub use crate::node::{
        FrameMeta, InputEvent, InputSet, Inputs, NodeContext, Output, Received, run_node,
    };
    pub use crate::params::Params;
    pub use crate::tensor::{DType, Element, TensorHeader, flags, now_ns};
}
