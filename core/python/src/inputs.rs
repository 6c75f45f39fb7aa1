//! A node's inputs from Python: an iterator of frame-aligned sets whose tensors are
//! read-only numpy views of the shared-memory samples.

use crate::arrays::{self, Access};
use crate::errors::IntoPy;
use crate::gil;
use crate::meta::{PyFrameMeta, PyHeader};
use gradeflow_core::node::{InputSet, Inputs, Received};
use numpy::PyUntypedArray;
use pyo3::exceptions::PyKeyError;
use pyo3::prelude::*;
use std::time::Duration;

/// The node's inputs: `for s in node.inputs(): …` yields each frame's set until every
/// input has ended or the node is asked to stop.
#[pyclass(name = "Inputs", module = "gradeflow", unsendable)]
pub struct PyInputs(Option<Inputs>);

impl PyInputs {
    pub fn new(inputs: Inputs) -> Self {
        PyInputs(Some(inputs))
    }
}

#[pymethods]
impl PyInputs {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PyInputSet>> {
        let Some(inputs) = self.0.as_mut() else {
            return Ok(None);
        };
        Ok(gil::released(py, || inputs.recv()).py()?.map(PyInputSet))
    }

    /// Never be woken by a producer: look for new data every `seconds` instead (for
    /// observers that must not compete with the graph's own consumers).
    fn polled(&mut self, seconds: f64) -> PyResult<()> {
        if let Some(inputs) = self.0.take() {
            self.0 = Some(inputs.polled(Duration::from_secs_f64(seconds.max(0.0))));
        }
        Ok(())
    }
}

/// The tensors of one frame. `s["depth"]` is a read-only numpy view of the sample in
/// shared memory, no copy; the view keeps the sample (and so the set) alive, so copy what
/// is kept beyond the frame (`s["depth"].copy()`): a consumer holds only a few samples of
/// each input at a time.
#[pyclass(name = "InputSet", module = "gradeflow", unsendable)]
pub struct PyInputSet(InputSet);

impl PyInputSet {
    fn received(&self, name: &str) -> PyResult<&Received> {
        self.0
            .get(name)
            .map_err(|e| PyKeyError::new_err(e.to_string()))
    }
}

/// A read-only view of a tensor of the set `owner`.
fn view<'py>(owner: &Bound<'py, PyInputSet>, name: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    let set = owner.borrow();
    let r = set.received(name)?;
    let bytes = r.bytes();
    // SAFETY: the payload lives in the sample the set holds; the view's base is the set,
    // which the view keeps alive, and the set's samples are never written.
    unsafe {
        arrays::view(
            owner.clone().into_any(),
            r.dtype(),
            r.shape(),
            bytes.as_ptr(),
            bytes.len(),
            Access::ReadOnly,
        )
    }
}

#[pymethods]
impl PyInputSet {
    /// Input `name`'s tensor, a read-only view; KeyError when it is missing from a partial
    /// set or not an input.
    fn __getitem__<'py>(
        slf: &Bound<'py, Self>,
        name: &str,
    ) -> PyResult<Bound<'py, PyUntypedArray>> {
        view(slf, name)
    }

    /// Input `name`'s tensor, or None when it is missing from a partial set.
    fn get<'py>(
        slf: &Bound<'py, Self>,
        name: &str,
    ) -> PyResult<Option<Bound<'py, PyUntypedArray>>> {
        if slf.borrow().0.try_get(name).is_none() {
            return Ok(None);
        }
        view(slf, name).map(Some)
    }

    fn __contains__(&self, name: &str) -> bool {
        self.0.try_get(name).is_some()
    }

    /// The inputs present in the set.
    fn keys(&self) -> Vec<String> {
        self.0.iter().map(|(n, _)| n.to_string()).collect()
    }

    /// Input `name`'s header as its producer sent it (times, sequence, epoch, flags).
    fn header(&self, name: &str) -> PyResult<PyHeader> {
        Ok(PyHeader::of(self.received(name)?.header()))
    }

    /// The set's frame id, earliest acquisition time and merged flags.
    #[getter]
    fn meta(&self) -> PyFrameMeta {
        PyFrameMeta(self.0.meta())
    }

    /// The frame id the set was aligned on.
    #[getter]
    fn frame_id(&self) -> u64 {
        self.0.frame_id()
    }

    fn __repr__(&self) -> String {
        format!(
            "InputSet(frame_id={}, inputs={:?})",
            self.0.frame_id(),
            self.keys()
        )
    }
}
