//! What can go wrong between a `frames.jsonl` and the tables and plots.

use std::path::PathBuf;

/// An error of reading records, comparing methods or plotting, naming the file, line,
/// method or metric it is about.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file that does not read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A line of `frames.jsonl` that is not a [`crate::FrameRecord`].
    #[error("{}:{line}: not a metrics record", path.display())]
    Record {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What does not match the record.
        #[source]
        source: serde_json::Error,
    },
    /// A paired comparison naming a method the results do not have.
    #[error("--paired {spec}: no method `{name}` (the graph scores {})", methods.join(", "))]
    UnknownMethod {
        /// The `A:B` given.
        spec: String,
        /// The method not found.
        name: String,
        /// The methods the results have.
        methods: Vec<String>,
    },
    /// A pair that is not two different methods.
    #[error("--paired {spec}: expected two different methods as A:B")]
    BadPair {
        /// The `A:B` given.
        spec: String,
    },
    /// The plots' font, compiled in, does not load.
    #[error("the embedded font does not load")]
    Font,
    /// A gallery image could not be drawn or written.
    #[error("gallery {}: {message}", path.display())]
    Gallery {
        /// The image.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A plot that cannot be drawn or written.
    #[error("plotting {what}: {message}")]
    Plot {
        /// What was plotted: a metric, or `sparsification`.
        what: String,
        /// The drawing backend's error.
        message: String,
    },
}
