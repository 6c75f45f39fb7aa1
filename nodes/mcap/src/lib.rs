//! MCAP recordings of graph edges.
//!
//! - [`format`]: the tensor message (our 96-byte header and the payload) and its schema.
//! - [`writer`]: writing a recording that stays readable however it ends.
//! - [`reader`]: streaming a recording back, truncated or not.
//! - [`view`]: Foxglove views of tensors (RawImage, CompressedImage, PointCloud, JSON).
//! - [`compare`]: two recordings frame by frame.
//!
//! The nodes are `gradeflow-record` and `gradeflow-replay`; `gradeflow record`, `gradeflow
//! replay` and `gradeflow compare` drive them from the command line.

pub mod compare;
pub mod format;
pub mod reader;
pub mod view;
pub mod writer;
