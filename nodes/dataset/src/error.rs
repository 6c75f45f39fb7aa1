//! The one error of reading and writing a split: the file, and what is wrong with it.

use std::path::PathBuf;

/// A split's file that cannot be read or written as the format says.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct DatasetError {
    /// The file (or, for the split as a whole, its directory).
    pub path: PathBuf,
    /// What is wrong with it.
    pub message: String,
}
