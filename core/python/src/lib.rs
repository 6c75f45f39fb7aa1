//! `gradeflow._native`: the gradeflow node SDK for Python, a thin layer over the Rust SDK
//! (`gradeflow_core::node`), so the handshake, alignment, end of stream, statistics and
//! contract checks are the Rust SDK's own. The Python package (`python/gradeflow`)
//! re-exports it; see its docstring and `docs/python.md`.

mod arrays;
mod contract;
mod errors;
mod gil;
mod inputs;
mod meta;
mod node;
mod outputs;

use pyo3::prelude::*;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(node::run, m)?)?;
    m.add_function(wrap_pyfunction!(meta::py_now_ns, m)?)?;
    m.add_class::<contract::PyContract>()?;
    m.add_class::<contract::PyPort>()?;
    m.add_class::<contract::PyParam>()?;
    m.add_class::<node::PyNode>()?;
    m.add_class::<node::PyFrames>()?;
    m.add_class::<meta::PyFrameMeta>()?;
    m.add_class::<meta::PyHeader>()?;
    m.add_class::<inputs::PyInputs>()?;
    m.add_class::<inputs::PyInputSet>()?;
    m.add_class::<outputs::PyOutput>()?;
    m.add_class::<outputs::PyLoan>()?;
    errors::register(m)?;
    let flags = PyModule::new(m.py(), "flags")?;
    flags.add("DEGRADED", gradeflow_core::tensor::flags::DEGRADED)?;
    flags.add(
        "PARTIAL_INPUTS",
        gradeflow_core::tensor::flags::PARTIAL_INPUTS,
    )?;
    m.add_submodule(&flags)?;
    Ok(())
}
