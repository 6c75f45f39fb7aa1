//! Environment the supervisor passes to every node.

/// The graph file (as `--graph`).
pub const GRAPH: &str = "GRADEFLOW_GRAPH";
/// The node's id in the graph (as `--node`).
pub const NODE: &str = "GRADEFLOW_NODE";
/// How often the node was restarted before this start (0 on the first).
pub const EPOCH: &str = "GRADEFLOW_EPOCH";
/// How many frames a source may emit (`--frames N` of the supervisor).
pub const MAX_FRAMES: &str = "GRADEFLOW_MAX_FRAMES";
/// Set when the supervisor started the node, not a person by hand.
pub const SUPERVISED: &str = "GRADEFLOW_SUPERVISED";
/// The host of a multi-host graph this node runs on.
pub const HOST: &str = "GRADEFLOW_HOST";
/// The node's frame accounting file ([`crate::counters`]).
pub const COUNTERS: &str = "GRADEFLOW_COUNTERS";
/// The graph's delivery profile the run applies ([`crate::graph::Graph::with_profile`]).
pub const PROFILE: &str = "GRADEFLOW_PROFILE";
/// Wall-clock time (ns since the UNIX epoch) the run's sources count their frame slots
/// from: when the supervisor started the run ([`crate::node::NodeContext::pacer`]).
pub const CLOCK_ORIGIN: &str = "GRADEFLOW_CLOCK_ORIGIN_NS";
