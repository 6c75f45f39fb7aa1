//! gradeflow over Zenoh: the key space, session configuration, the encodings remote users
//! read (raw tensors, ROS 2 `sensor_msgs/msg/Image`, PNG previews, JSON) and node health.
//!
//! The nodes: [`export`] (`gradeflow-bridge`) republishes graph outputs (remote monitoring,
//! and the sending end of a multi-host link); [`import`] (`gradeflow-bridge-import`) is the
//! receiving end of a link. `gradeflow monitor` (in the CLI) is a client of both. Each node
//! module is its contract and its body; the binaries only hand them to `run_node`, and
//! `tests/in_process.rs` runs them in process through `gradeflow_core::testing`, with real
//! Zenoh sessions on loopback.

#![warn(missing_docs)]

pub mod encode;
pub mod export;
pub mod import;
pub mod keys;
pub mod session;
pub mod status;
