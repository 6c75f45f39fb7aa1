//! The running node as Python sees it: [`run`], which hands the body a [`PyNode`], and
//! what the node gives the body: params, ports, the source pacer and stop requests.

use crate::contract::PyContract;
use crate::errors::{self, IntoPy};
use crate::gil;
use crate::inputs::PyInputs;
use crate::meta::PyFrameMeta;
use crate::outputs::PyOutput;
use gradeflow_core::contract::ParamKind;
use gradeflow_core::error::{Error, ErrorKind};
use gradeflow_core::node::{NodeContext, Pacer, run_node_with_args};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use std::cell::Cell;
use std::rc::Rc;
use std::time::Duration;

/// Run `body(node)` as the node the arguments `argv` name (`--graph G --node ID`, or the
/// supervisor's environment), answering `--contract` with `contract` instead. Returns the
/// exit status, which `gradeflow.run` exits with: 0, 78 for a configuration or contract
/// error (never restarted), else 1. End of stream is sent on every output when the body
/// returns; an exception it raises is logged with its traceback.
#[pyfunction]
pub fn run(py: Python<'_>, contract: PyContract, body: Py<PyAny>, argv: Vec<String>) -> u8 {
    run_node_with_args(contract.0, argv, |ctx| {
        let alive = Rc::new(Cell::new(true));
        let node = PyNode {
            scope: Scope {
                ctx: ctx as *const NodeContext,
                alive: alive.clone(),
            },
        };
        let result = Py::new(py, node).and_then(|node| body.call1(py, (node,)));
        // The node and everything the body kept of it outlive the context; from now on
        // they refuse to be used.
        alive.set(false);
        match result {
            Ok(_) => Ok(()),
            Err(err) => errors::from_body(py, err).map_or(Ok(()), Err),
        }
    })
}

/// Access to the node's context for as long as the body runs.
#[derive(Clone)]
pub struct Scope {
    ctx: *const NodeContext,
    alive: Rc<Cell<bool>>,
}

impl Scope {
    /// The context, unless the body has returned.
    pub fn get(&self) -> PyResult<&NodeContext> {
        if !self.alive.get() {
            return Err(PyRuntimeError::new_err(
                "the node has finished: its body returned",
            ));
        }
        // SAFETY: `run` clears `alive` before the context it points to goes away, and the
        // unsendable classes holding a scope never leave the thread that runs the body.
        Ok(unsafe { &*self.ctx })
    }
}

/// The running node, handed to the body: `def body(node): …`.
#[pyclass(name = "Node", module = "gradeflow", unsendable)]
pub struct PyNode {
    scope: Scope,
}

impl PyNode {
    fn ctx(&self) -> PyResult<&NodeContext> {
        self.scope.get()
    }
}

#[pymethods]
impl PyNode {
    /// The node's id in the graph.
    #[getter]
    fn id(&self) -> PyResult<String> {
        Ok(self.ctx()?.id().to_string())
    }

    /// The restart epoch of this process (0 on the first start).
    #[getter]
    fn epoch(&self) -> PyResult<u32> {
        Ok(self.ctx()?.epoch())
    }

    /// `--frames N` of the supervisor: how many frames a source may emit (None: no limit).
    #[getter]
    fn frame_limit(&self) -> PyResult<Option<u64>> {
        Ok(self.ctx()?.frame_limit())
    }

    /// Arguments from the graph's `args` not consumed by the SDK.
    #[getter]
    fn args(&self) -> PyResult<Vec<String>> {
        Ok(self.ctx()?.args().to_vec())
    }

    /// Param `name` from the graph, else the contract's default, as the Python value of
    /// its kind (a float param given as an integer is a float, a path param the file's
    /// path resolved against the graph file's directory).
    fn param<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        let ctx = self.ctx()?;
        let value: serde_json::Value = ctx.param(name).py()?;
        let kind = ctx.contract().find_param(name).map(|p| p.kind);
        let float = kind == Some(ParamKind::Float);
        if float && let Some(x) = value.as_f64() {
            return Ok(x.into_pyobject(py)?.into_any());
        }
        if kind == Some(ParamKind::Path)
            && let Some(file) = value.as_str()
        {
            let path = ctx.graph().dir().join(file);
            return Ok(path.into_pyobject(py)?.into_any());
        }
        pythonize::pythonize(py, &value).map_err(|e| {
            errors::to_py(Error::new(
                ErrorKind::Configuration,
                format!("param {name:?}: {e}"),
            ))
        })
    }

    /// Output `name`, as the graph declares it.
    fn output(&self, name: &str) -> PyResult<PyOutput> {
        Ok(PyOutput::new(self.ctx()?.output(name).py()?))
    }

    /// The node's connected inputs: iterate for frame-aligned sets (`aligned=False`: each
    /// frame of each input alone, in arrival order).
    #[pyo3(signature = (aligned=true))]
    fn inputs(&self, aligned: bool) -> PyResult<PyInputs> {
        let ctx = self.ctx()?;
        let inputs = if aligned {
            ctx.inputs()
        } else {
            ctx.inputs_unaligned()
        };
        Ok(PyInputs::new(inputs.py()?))
    }

    /// A source's frames at `rate_hz` (0: as fast as consumers take them): iterate for the
    /// metadata of each new frame, until a stop request or the frame limit. After a restart
    /// it resumes where the last incarnation stopped.
    fn frames(&self, rate_hz: f64) -> PyResult<PyFrames> {
        let pacer = self.ctx()?.pacer(rate_hz);
        Ok(PyFrames {
            scope: self.scope.clone(),
            pacer,
        })
    }

    /// Whether the node should keep going (no stop request).
    fn running(&self) -> PyResult<bool> {
        Ok(self.ctx()?.running())
    }

    /// Sleep `seconds`, waking early on a stop request; returns whether to keep going.
    fn sleep(&self, py: Python<'_>, seconds: f64) -> PyResult<bool> {
        let d = Duration::try_from_secs_f64(seconds.max(0.0)).unwrap_or(Duration::MAX);
        let ctx = self.ctx()?;
        Ok(gil::released(py, || ctx.sleep(d)))
    }

    /// Count frames lost without a queue noticing: `remote` for frames lost between hosts,
    /// `malformed` for messages rejected on arrival.
    #[pyo3(signature = (remote=0, malformed=0))]
    fn count_dropped(&self, remote: u64, malformed: u64) -> PyResult<()> {
        self.ctx()?.count_dropped(remote, malformed);
        Ok(())
    }
}

/// A source's paced frames: `for meta in node.frames(10.0): …`.
#[pyclass(name = "Frames", module = "gradeflow", unsendable)]
pub struct PyFrames {
    scope: Scope,
    pacer: Pacer,
}

#[pymethods]
impl PyFrames {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PyFrameMeta>> {
        let ctx = self.scope.get()?;
        let pacer = &mut self.pacer;
        Ok(gil::released(py, || ctx.next_frame(pacer)).map(PyFrameMeta))
    }
}
