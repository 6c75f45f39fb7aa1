//! Errors across the language boundary. An SDK error reaches Python as an exception whose
//! class is its kind; an exception that leaves a node's body comes back as an SDK error of
//! that kind (any other exception is a failure of the node's own code), with its
//! traceback, so the exit class the supervisor acts on is the SDK's in both languages.

use gradeflow_core::error::{Error, ErrorKind};
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PySystemExit};
use pyo3::prelude::*;
use pyo3::types::PyModule;

pyo3::create_exception!(
    gradeflow,
    GradeflowError,
    PyException,
    "An error of the gradeflow SDK; its subclass is the error's kind."
);
pyo3::create_exception!(
    gradeflow,
    ConfigurationError,
    GradeflowError,
    "The graph, a param or a file the configuration names is wrong: the node exits 78 and is never restarted."
);
pyo3::create_exception!(
    gradeflow,
    ContractError,
    GradeflowError,
    "A port or tensor does not honour its declared name, dtype or shape: exit 78, never restarted."
);
pyo3::create_exception!(
    gradeflow,
    TransportError,
    GradeflowError,
    "Shared memory, events or a network link failed: the restart policy applies."
);
pyo3::create_exception!(
    gradeflow,
    IoError,
    GradeflowError,
    "A file, socket or device failed while the node ran: the restart policy applies."
);
pyo3::create_exception!(
    gradeflow,
    ModelError,
    GradeflowError,
    "A learned model failed to load or to run: the restart policy applies."
);

/// Register the exception classes on the module, under the names Python users catch.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<GradeflowError>())?;
    m.add("ConfigurationError", py.get_type::<ConfigurationError>())?;
    m.add("ContractError", py.get_type::<ContractError>())?;
    m.add("TransportError", py.get_type::<TransportError>())?;
    m.add("IoError", py.get_type::<IoError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    Ok(())
}

/// An SDK error as the exception of its kind, with the error's whole chain as message.
pub fn to_py(e: Error) -> PyErr {
    let message = e.report().to_string();
    match e.kind() {
        ErrorKind::Configuration => ConfigurationError::new_err(message),
        ErrorKind::Contract => ContractError::new_err(message),
        ErrorKind::Transport => TransportError::new_err(message),
        ErrorKind::Io => IoError::new_err(message),
        ErrorKind::Model => ModelError::new_err(message),
        ErrorKind::Node => GradeflowError::new_err(message),
    }
}

/// A result of the SDK as one of Python.
pub trait IntoPy<T> {
    /// The error, if any, as the exception of its kind.
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for gradeflow_core::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

/// What an exception that left the node's body means to the SDK: `None` for a stop (an
/// interrupt, or `sys.exit(0)`), else the error of its kind, which carries the
/// exception's traceback, indented under its first line so that the supervisor shows it
/// with the error and only once.
pub fn from_body(py: Python<'_>, err: PyErr) -> Option<Error> {
    if err.is_instance_of::<PyKeyboardInterrupt>(py) {
        return None;
    }
    if err.is_instance_of::<PySystemExit>(py) {
        let code = err.value(py).getattr("code").ok();
        if code.is_none_or(|c| c.is_none() || c.extract::<i64>().is_ok_and(|c| c == 0)) {
            return None;
        }
    }
    let kind = [
        (
            py.get_type::<ConfigurationError>(),
            ErrorKind::Configuration,
        ),
        (py.get_type::<ContractError>(), ErrorKind::Contract),
        (py.get_type::<TransportError>(), ErrorKind::Transport),
        (py.get_type::<IoError>(), ErrorKind::Io),
        (py.get_type::<ModelError>(), ErrorKind::Model),
    ]
    .into_iter()
    .find(|(class, _)| err.get_type(py).is_subclass(class).unwrap_or(false))
    .map_or(ErrorKind::Node, |(_, kind)| kind);
    // An SDK error says what it is; any other exception is named as the user's.
    let from_sdk = err
        .get_type(py)
        .is_subclass(&py.get_type::<GradeflowError>())
        .unwrap_or(false);
    let summary = if from_sdk {
        err.value(py).to_string()
    } else {
        format!("Python exception in the node's body: {err}")
    };
    let mut text = summary;
    if let Some(tb) = traceback(py, &err) {
        for line in tb.lines() {
            text.push_str("\n    ");
            text.push_str(line);
        }
    }
    Some(Error::new(kind, text))
}

/// The exception formatted as Python prints it, traceback first.
fn traceback(py: Python<'_>, err: &PyErr) -> Option<String> {
    let lines = py
        .import("traceback")
        .ok()?
        .call_method1(
            "format_exception",
            (err.get_type(py), err.value(py), err.traceback(py)),
        )
        .ok()?;
    let lines: Vec<String> = lines.extract().ok()?;
    Some(lines.concat().trim_end().to_string())
}
