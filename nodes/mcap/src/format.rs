//! The tensor message in MCAP: the 96-byte [`TensorHeader`] followed by the payload, the
//! same bytes the producer wrote to shared memory, so a replay is bit-exact. The layout is
//! documented in the channel's schema ([`gradeflow_core::wire`]), for readers outside gradeflow.

pub use gradeflow_core::wire::{HEADER_BYTES, decode, encode};

/// Schema of tensor channels; its data is the layout description.
pub const TENSOR_SCHEMA: &str = "gradeflow.Tensor";
/// There is no registered encoding for a documented binary layout; MCAP allows custom ones.
pub const TENSOR_SCHEMA_ENCODING: &str = "gradeflow.tensor.v1";
/// Message encoding of tensor channels: the header and payload bytes.
pub const TENSOR_MESSAGE_ENCODING: &str = "gradeflow.tensor.v1";
/// The layout description (channel metadata: `port`, `dtype`, `shape` as declared).
pub const TENSOR_SCHEMA_DOC: &str = gradeflow_core::wire::FORMAT_DOC;
/// The graph that was recorded, as an attachment.
pub const GRAPH_ATTACHMENT: &str = "graph.toml";
/// Metadata record written at the end of a recording: per-topic counts.
pub const SUMMARY_METADATA: &str = "gradeflow.recording";
