//! The metadata of a frame, and a received tensor's header, as Python values.

use gradeflow_core::node::FrameMeta;
use gradeflow_core::tensor::{TensorHeader, now_ns};
use pyo3::prelude::*;

/// The metadata that travels with a frame: pass a set's `meta` to `publish` so results
/// carry their source frame.
#[pyclass(name = "FrameMeta", module = "gradeflow", frozen, from_py_object)]
#[derive(Clone, Copy)]
pub struct PyFrameMeta(pub FrameMeta);

#[pymethods]
impl PyFrameMeta {
    /// Frame `frame_id`, acquired at `acq_time_ns` (ns since the Unix epoch; default: now),
    /// with `flags`.
    #[new]
    #[pyo3(signature = (frame_id, acq_time_ns=None, flags=0))]
    fn new(frame_id: u64, acq_time_ns: Option<u64>, flags: u32) -> Self {
        PyFrameMeta(FrameMeta {
            frame_id,
            acq_time_ns: acq_time_ns.unwrap_or_else(now_ns),
            flags,
        })
    }

    /// The source frame's number, by which inputs are aligned.
    #[getter]
    fn frame_id(&self) -> u64 {
        self.0.frame_id
    }

    /// When the source acquired the frame (ns since the Unix epoch; 0: unknown).
    #[getter]
    fn acq_time_ns(&self) -> u64 {
        self.0.acq_time_ns
    }

    /// Flags such as degraded (`gradeflow.flags`).
    #[getter]
    fn flags(&self) -> u32 {
        self.0.flags
    }

    fn __repr__(&self) -> String {
        format!(
            "FrameMeta(frame_id={}, acq_time_ns={}, flags={:#x})",
            self.0.frame_id, self.0.acq_time_ns, self.0.flags
        )
    }
}

/// A received tensor's header, as its producer sent it.
#[pyclass(name = "Header", module = "gradeflow", frozen, get_all)]
pub struct PyHeader {
    /// The element type's name (`f32`, …).
    pub dtype: String,
    /// The extents, outermost first.
    pub shape: Vec<u64>,
    /// The source frame it belongs to.
    pub frame_id: u64,
    /// When the source acquired the frame (ns since the Unix epoch).
    pub acq_time_ns: u64,
    /// When the producer sent it (ns since the Unix epoch).
    pub pub_time_ns: u64,
    /// Its number in the producer's sequence on this output.
    pub seq: u64,
    /// The producer's restart epoch.
    pub epoch: u32,
    /// Flags such as degraded or partial inputs.
    pub flags: u32,
}

impl PyHeader {
    /// The Python view of `h`.
    pub fn of(h: &TensorHeader) -> PyHeader {
        PyHeader {
            dtype: h.dtype().map_or("?".into(), |d| d.to_string()),
            shape: h.shape().to_vec(),
            frame_id: h.frame_id,
            acq_time_ns: h.acq_time_ns,
            pub_time_ns: h.pub_time_ns,
            seq: h.seq,
            epoch: h.epoch,
            flags: h.flags,
        }
    }
}

/// The wall clock as the tensor headers stamp it (ns since the Unix epoch).
#[pyfunction(name = "now_ns")]
pub fn py_now_ns() -> u64 {
    now_ns()
}
