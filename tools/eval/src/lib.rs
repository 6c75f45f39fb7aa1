//! Evaluation as a library: the record the metrics node writes for every frame, the list of
//! metrics, and what `gradeflow eval` computes from the records — medians and IQRs per smoke
//! stratum, paired ratios with bootstrap intervals, how well an uncertainty ranks its errors,
//! tables and plots. The CLI only parses
//! arguments and runs the graph; the metrics node depends on this crate for the record and
//! the metric list, so the two cannot disagree on either.

#![warn(missing_docs)]

pub mod bootstrap;
pub mod condition;
pub mod episode;
pub mod error;
#[cfg(feature = "plot")]
pub mod gallery;
pub mod metric;
pub mod paired;
#[cfg(feature = "plot")]
pub mod plot;
pub mod quartiles;
pub mod record;
pub mod results;
pub mod table;
pub mod uncertainty;

pub use condition::{Condition, Group};
pub use episode::Block;
pub use error::EvalError;
pub use metric::{Metric, MetricValues};
pub use quartiles::Quartiles;
pub use record::{Flag, FrameMetrics, FrameRecord};
pub use results::Results;
pub use uncertainty::Sparsification;

/// The metrics node's inputs that are not predictions; every other input is a method.
pub const NOT_METHODS: [&str; 3] = ["depth", "intrinsics", "smoke"];
