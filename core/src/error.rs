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

/// The exit status of a node that stopped on a configuration error (sysexits' EX_CONFIG):
/// the supervisor fails the graph at once instead of restarting the node into the same error.
pub const EXIT_CONFIG: u8 = 78;

impl Error {
    /// Whether the error lies in the graph, a param or a file the node was given, which a
    /// restart cannot mend (as opposed to a crash or a transient transport failure).
    pub fn is_configuration(&self) -> bool {
        matches!(
            self,
            Error::Graph(_) | Error::Param { .. } | Error::Contract(_)
        )
    }

    pub fn transport(context: impl Into<String>, e: impl std::fmt::Debug) -> Error {
        Error::Transport {
            context: context.into(),
            detail: format!("{e:?}"),
        }
    }
}
