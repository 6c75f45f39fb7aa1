//! Errors of the gradeflow core: a kind for every error, a source chain below it, and the
//! exit class the kind maps to, which is how the supervisor tells a bad param from a crash.

use crate::graph::GraphError;
use std::fmt;

/// The crate's result, failing with [`Error`] unless told otherwise.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Any error that can sit below an [`Error`] in its source chain.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What went wrong, in the terms that decide what happens next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The graph, a param, or a file or address the configuration names: a restart runs
    /// into the same error.
    Configuration,
    /// A port or tensor that does not honour its declared contract (name, dtype, shape).
    Contract,
    /// Shared memory, events or a network link failed.
    Transport,
    /// A file, socket or device failed while the node ran.
    Io,
    /// A learned model failed to load or to run.
    Model,
    /// The node's own code failed: an exception raised in a Python node's body.
    Node,
}

impl ErrorKind {
    /// How a node that stops on an error of this kind exits.
    pub fn exit_class(self) -> ExitClass {
        match self {
            ErrorKind::Configuration | ErrorKind::Contract => ExitClass::Configuration,
            ErrorKind::Transport | ErrorKind::Io | ErrorKind::Model | ErrorKind::Node => {
                ExitClass::Failure
            }
        }
    }
}

/// What a node's exit status tells the supervisor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExitClass {
    /// The node's configuration is wrong: fail the graph at once, naming the node, and
    /// never restart into the same error.
    Configuration,
    /// The node failed while running: its restart policy applies.
    Failure,
}

impl ExitClass {
    /// The exit status of a configuration error (sysexits' `EX_CONFIG`).
    pub const CONFIGURATION_CODE: u8 = 78;
    /// The exit status of any other failure.
    pub const FAILURE_CODE: u8 = 1;

    /// The status a node exits with.
    pub fn code(self) -> u8 {
        match self {
            ExitClass::Configuration => Self::CONFIGURATION_CODE,
            ExitClass::Failure => Self::FAILURE_CODE,
        }
    }

    /// The class of a non-zero exit status; any code but 78 is a failure, since a node
    /// that crashes or is killed says nothing about its configuration.
    pub fn of_code(code: i32) -> ExitClass {
        if code == i32::from(Self::CONFIGURATION_CODE) {
            ExitClass::Configuration
        } else {
            ExitClass::Failure
        }
    }
}

/// An error of the gradeflow core or of a node.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The graph file cannot be read or is invalid.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// A param of the node's graph entry is missing, mistyped or out of range.
    #[error("param {name:?}: {message}")]
    Param {
        /// The param, as the graph spells it.
        name: String,
        /// Why it is refused.
        message: String,
    },
    /// A port is missing, or a tensor does not match the port's declared type.
    #[error("{0}")]
    Port(String),
    /// The graph's node entry does not honour the node's contract.
    #[error("{0}")]
    Contract(String),
    /// What was being done when a source error (if any) stopped it.
    #[error("{doing}")]
    Failed {
        /// The error's kind, which decides the exit class.
        kind: ErrorKind,
        /// What was being done, e.g. "cannot open service \"radar/iq\"".
        doing: String,
        /// The error that stopped it.
        #[source]
        source: Option<BoxError>,
    },
}

impl Error {
    /// An error of `kind` with no source below it.
    pub fn new(kind: ErrorKind, doing: impl Into<String>) -> Error {
        Error::Failed {
            kind,
            doing: doing.into(),
            source: None,
        }
    }

    /// A configuration error with no source below it.
    pub fn configuration(doing: impl Into<String>) -> Error {
        Error::new(ErrorKind::Configuration, doing)
    }

    /// The error's kind.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Graph(_) | Error::Param { .. } => ErrorKind::Configuration,
            Error::Port(_) | Error::Contract(_) => ErrorKind::Contract,
            Error::Failed { kind, .. } => *kind,
        }
    }

    /// How a node that stops on this error exits.
    pub fn exit_class(&self) -> ExitClass {
        self.kind().exit_class()
    }

    /// The error and every source below it on one line, `doing: cause: cause`, for logs.
    pub fn report(&self) -> Report<'_> {
        Report(self)
    }
}

impl From<std::io::Error> for Error {
    fn from(source: std::io::Error) -> Error {
        Error::Failed {
            kind: ErrorKind::Io,
            doing: "I/O failed".into(),
            source: Some(source.into()),
        }
    }
}

/// An [`Error`] with its source chain, as [`Error::report`] gives it.
pub struct Report<'a>(&'a Error);

impl fmt::Display for Report<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)?;
        let mut source = std::error::Error::source(self.0);
        while let Some(s) = source {
            write!(f, ": {s}")?;
            source = s.source();
        }
        Ok(())
    }
}

/// Attach what was being done, and the error's kind, to a failed result.
pub trait Context<T> {
    /// Wrap the error as the source of an error of `kind` saying `doing`.
    fn context(self, kind: ErrorKind, doing: impl Into<String>) -> Result<T>;

    /// Like [`context`](Context::context), with `doing` built only on failure (for hot paths).
    fn with_context(self, kind: ErrorKind, doing: impl FnOnce() -> String) -> Result<T>;
}

impl<T, E: Into<BoxError>> Context<T> for std::result::Result<T, E> {
    fn context(self, kind: ErrorKind, doing: impl Into<String>) -> Result<T> {
        self.map_err(|source| Error::Failed {
            kind,
            doing: doing.into(),
            source: Some(source.into()),
        })
    }

    fn with_context(self, kind: ErrorKind, doing: impl FnOnce() -> String) -> Result<T> {
        self.map_err(|source| Error::Failed {
            kind,
            doing: doing(),
            source: Some(source.into()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_walks_the_source_chain_and_the_kind_decides_the_exit_class() {
        let io = std::io::Error::new(std::io::ErrorKind::AddrInUse, "address in use");
        let inner: Result<()> = Err(io).context(ErrorKind::Io, "cannot bind 0.0.0.0:4098");
        let outer = inner.context(ErrorKind::Transport, "capture socket");
        let e = outer.unwrap_err();
        assert_eq!(e.to_string(), "capture socket");
        assert_eq!(
            e.report().to_string(),
            "capture socket: cannot bind 0.0.0.0:4098: address in use"
        );
        assert_eq!(e.kind(), ErrorKind::Transport);
        assert_eq!(e.exit_class(), ExitClass::Failure);
        let bad = Error::Param {
            name: "rate_hz".into(),
            message: "must be > 0".into(),
        };
        assert_eq!(bad.exit_class(), ExitClass::Configuration);
        assert_eq!(
            Error::Port("x".into()).exit_class(),
            ExitClass::Configuration
        );
    }

    #[test]
    fn only_the_configuration_code_reads_back_as_configuration() {
        for class in [ExitClass::Configuration, ExitClass::Failure] {
            assert_eq!(ExitClass::of_code(class.code().into()), class);
        }
        for other in [2, 101, 134, 137, -1] {
            assert_eq!(ExitClass::of_code(other), ExitClass::Failure);
        }
    }

    #[test]
    fn a_closure_builds_the_message_only_on_failure() {
        let ok: std::result::Result<u8, std::io::Error> = Ok(3);
        let got = ok.with_context(ErrorKind::Io, || unreachable!("built on success"));
        assert_eq!(got.unwrap(), 3);
        let text: std::result::Result<(), String> = Err("no such profile".into());
        let e = text
            .context(ErrorKind::Configuration, "profile")
            .unwrap_err();
        assert_eq!(e.report().to_string(), "profile: no such profile");
    }
}
