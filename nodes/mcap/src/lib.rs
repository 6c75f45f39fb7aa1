//! MCAP recordings of graph edges.
//!
//! - [`format`]: the tensor message (our 96-byte header and the payload) and its schema.
//! - [`writer`]: writing a recording that stays readable however it ends.
//! - [`reader`]: streaming a recording back, truncated or not.
//! - [`view`]: Foxglove views of tensors (RawImage, CompressedImage, PointCloud, JSON).
//! - [`compare`]: two recordings frame by frame.
//! - [`record`] and [`replay`]: the `gradeflow-record` and `gradeflow-replay` nodes (each a
//!   `contract` and a `run`, which the binaries run and `tests/in_process.rs` runs in the
//!   test process); `gradeflow record`, `gradeflow replay` and `gradeflow compare` drive
//!   them from the command line.

#![warn(missing_docs)]

pub mod compare;
pub mod format;
pub mod reader;
pub mod record;
pub mod replay;
pub mod view;
pub mod writer;
