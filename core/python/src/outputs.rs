//! A node's outputs from Python: publish a numpy array (one copy, into the loaned
//! sample), or loan the sample and fill a writable numpy view of it in place (none).

use crate::arrays::{self, Access};
use crate::errors::{IntoPy, to_py};
use crate::gil;
use crate::meta::PyFrameMeta;
use gradeflow_core::Error;
use gradeflow_core::graph::{Dim, spec::shape_to_string};
use gradeflow_core::node::{Loan, Output};
use numpy::{PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyWeakrefMethods, PyWeakrefReference};

/// One of the node's outputs.
#[pyclass(name = "Output", module = "gradeflow", unsendable)]
pub struct PyOutput(Output);

impl PyOutput {
    pub fn new(output: Output) -> Self {
        PyOutput(output)
    }
}

#[pymethods]
impl PyOutput {
    /// The output's name in the graph.
    #[getter]
    fn name(&self) -> &str {
        self.0.name()
    }

    /// The declared dtype's name.
    #[getter]
    fn dtype(&self) -> String {
        self.0.spec().dtype.to_string()
    }

    /// The declared shape: extents, and symbols for free ones.
    #[getter]
    fn shape<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        self.0
            .spec()
            .shape
            .iter()
            .map(|d| match d {
                Dim::Fixed(n) => Ok(n.into_pyobject(py)?.into_any()),
                Dim::Symbol(s) => Ok(s.into_pyobject(py)?.into_any()),
            })
            .collect()
    }

    /// Publish a copy of `array`, a numpy array of the output's dtype whose shape fits the
    /// declared one, as frame `meta`. A wrong dtype or shape raises ContractError naming
    /// the output; nothing is converted silently.
    fn publish(&self, py: Python<'_>, meta: PyFrameMeta, array: &Bound<'_, PyAny>) -> PyResult<()> {
        let array = array.cast::<PyUntypedArray>().map_err(|_| {
            PyTypeError::new_err(format!(
                "output {:?}: publish takes a numpy array, not {}",
                self.0.name(),
                array
                    .get_type()
                    .name()
                    .map_or("?".into(), |n| n.to_string())
            ))
        })?;
        let declared = self.0.spec().dtype;
        if !arrays::is_dtype(py, &array.dtype(), declared) {
            return Err(to_py(Error::Port(format!(
                "output {:?} is declared {declared} but the array is {}",
                self.0.name(),
                array.dtype()
            ))));
        }
        let contiguous = if array.is_c_contiguous() {
            array.clone()
        } else {
            py.import("numpy")?
                .call_method1("ascontiguousarray", (array,))?
                .cast_into::<PyUntypedArray>()?
        };
        let shape: Vec<u64> = contiguous.shape().iter().map(|&n| n as u64).collect();
        let mut loan = gil::released(py, || self.0.loan(meta.0, &shape)).py()?;
        let dst = loan.payload_mut();
        // SAFETY: the array is C-contiguous with the output's dtype and the loan's shape,
        // so its data is exactly `dst.len()` bytes, and it is not the loaned sample.
        unsafe {
            let src = (*contiguous.as_array_ptr()).fields.data as *const u8;
            std::ptr::copy_nonoverlapping(src, dst.as_mut_ptr(), dst.len());
        }
        gil::released(py, || loan.send()).py()
    }

    /// Loan the next sample for frame `meta`, of `shape` (default: the declared shape,
    /// when it has no symbols), to fill in place: `with out.loan(meta) as buf: buf[:] = …`
    /// sends it at the end of the block (and returns it unsent if the block raises).
    #[pyo3(signature = (meta, shape=None))]
    fn loan(&self, py: Python<'_>, meta: PyFrameMeta, shape: Option<Vec<u64>>) -> PyResult<PyLoan> {
        let shape = match shape {
            Some(s) => s,
            None => self
                .0
                .spec()
                .shape
                .iter()
                .map(|d| match d {
                    Dim::Fixed(n) => Ok(*n),
                    Dim::Symbol(_) => Err(PyTypeError::new_err(format!(
                        "output {:?} is declared {}: give the loan's shape",
                        self.0.name(),
                        shape_to_string(&self.0.spec().shape)
                    ))),
                })
                .collect::<PyResult<_>>()?,
        };
        let loan = gil::released(py, || self.0.loan(meta.0, &shape)).py()?;
        Ok(PyLoan {
            output: self.0.clone(),
            loan: Some(loan),
            shape,
            views: vec![],
        })
    }

    /// Send end of stream now (it is sent on every output when the body returns).
    fn finish(&self, py: Python<'_>) -> PyResult<()> {
        gil::released(py, || self.0.finish()).py()
    }
}

/// A loaned output sample: `array` is a writable numpy view of it in shared memory.
/// Write it in full (it holds stale bytes of earlier frames), then `send()`, or use the
/// loan as a context manager. Its views become read-only once it is sent: write only
/// before that, and keep no other view of it.
#[pyclass(name = "Loan", module = "gradeflow", unsendable)]
pub struct PyLoan {
    /// Keeps the output's shared memory mapped for as long as a view of it lives.
    output: Output,
    loan: Option<Loan>,
    shape: Vec<u64>,
    /// The views handed out, made read-only at the send.
    views: Vec<Py<PyWeakrefReference>>,
}

impl PyLoan {
    fn close_views(&mut self, py: Python<'_>) -> PyResult<()> {
        for view in self.views.drain(..) {
            if let Some(array) = view.bind(py).upgrade() {
                array.call_method("setflags", (), Some(&[("write", false)].into_py_dict(py)?))?;
            }
        }
        Ok(())
    }
}

#[pymethods]
impl PyLoan {
    /// A writable view of the sample (no copy).
    #[getter]
    fn array<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyUntypedArray>> {
        let (ptr, len, dtype, shape) = {
            let mut this = slf.borrow_mut();
            let dtype = this.output.spec().dtype;
            let shape = this.shape.clone();
            let loan = this
                .loan
                .as_mut()
                .ok_or_else(|| PyRuntimeError::new_err("the loan was sent"))?;
            let payload = loan.payload_mut();
            (payload.as_mut_ptr(), payload.len(), dtype, shape)
        };
        // SAFETY: the payload stays at its address until the loan is sent or dropped, and
        // the loan is the view's base; the segment stays mapped while the loan holds the
        // output. No Rust reference to the payload outlives this call.
        let view = unsafe {
            arrays::view(
                slf.clone().into_any(),
                dtype,
                &shape,
                ptr,
                len,
                Access::Writable,
            )?
        };
        let weak = PyWeakrefReference::new(&view)?.unbind();
        slf.borrow_mut().views.push(weak);
        Ok(view)
    }

    /// Send the sample to the output's consumers.
    fn send(&mut self, py: Python<'_>) -> PyResult<()> {
        let loan = self
            .loan
            .take()
            .ok_or_else(|| PyRuntimeError::new_err("the loan was already sent"))?;
        self.close_views(py)?;
        gil::released(py, || loan.send()).py()
    }

    fn __enter__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyUntypedArray>> {
        Self::array(slf)
    }

    /// Send unless the block raised; then return the sample unsent.
    fn __exit__(
        &mut self,
        py: Python<'_>,
        exc_type: Option<&Bound<'_, PyAny>>,
        _exc: Option<&Bound<'_, PyAny>>,
        _tb: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        if exc_type.is_some_and(|t| !t.is_none()) {
            self.close_views(py)?;
            self.loan = None;
            return Ok(false);
        }
        self.send(py)?;
        Ok(false)
    }
}
