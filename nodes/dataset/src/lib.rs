//! The `gradeflow simulate` split format, declared once in [`format`], with its writer
//! (what `gradeflow simulate` uses) and its frame-by-frame reader (what the node uses): each
//! array is frame-major (`[N, …]`), so frame i is one contiguous read at a known offset, and
//! a multi-gigabyte `radar.npy` is never loaded whole.
//!
//! The `gradeflow-dataset` node is [`contract`] and [`run`] (the `node` module), which
//! `main` runs and `tests/in_process.rs` runs in the test process.

#![warn(missing_docs)]

pub mod array;
pub mod error;
pub mod format;
mod node;
pub mod writer;

pub use array::FrameArray;
pub use error::DatasetError;
pub use node::{DatasetParams, contract, run};
