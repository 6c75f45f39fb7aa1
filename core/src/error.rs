//! Errors of the gradeflow core.

use crate::graph::GraphError;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Graph(#[from] GraphError),
    #[error("{context}: {detail}")]
    Transport { context: String, detail: String },
    #[error("param {name:?}: {message}")]
    Param { name: String, message: String },
    /// A port is missing, or a tensor does not match the port's declared type.
    #[error("{0}")]
    Port(String),
    /// The graph's node entry does not honour the node's contract.
    #[error("{0}")]
    Contract(String),
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

impl Error {
    pub fn transport(context: impl Into<String>, e: impl std::fmt::Debug) -> Error {
        Error::Transport {
            context: context.into(),
            detail: format!("{e:?}"),
        }
    }
}
