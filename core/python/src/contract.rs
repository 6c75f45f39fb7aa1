//! A Python node's contract: the same [`Contract`] a Rust node declares, built with the
//! same builder calls, so `--contract` answers, `gradeflow check` and the entry check at
//! start treat Python and Rust nodes alike.

use gradeflow_core::contract::{Contract, ParamContract, ParamKind, PortContract};
use gradeflow_core::graph::Dim;
use gradeflow_core::tensor::DType;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A dtype by its gradeflow name (`u8 u16 i16 i32 u32 u64 f32 f64 c32`).
pub fn parse_dtype(name: &str) -> PyResult<DType> {
    DType::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "unknown dtype {name:?} (one of u8 u16 i16 i32 u32 u64 f32 f64 c32)"
        ))
    })
}

/// What a node accepts and produces: its ports and params. Builder calls return a new
/// contract: `Contract("scale", "multiplies").input(Port("in")).output(Port("out"))`.
#[pyclass(name = "Contract", module = "gradeflow", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyContract(pub Contract);

#[pymethods]
impl PyContract {
    /// A contract for nodes of `kind`, described by `summary`.
    #[new]
    fn new(kind: &str, summary: &str) -> Self {
        PyContract(Contract::new(kind, summary))
    }

    /// The contract with input `port`.
    fn input(&self, port: PyPort) -> Self {
        PyContract(self.0.clone().input(port.0))
    }

    /// The contract with output `port`.
    fn output(&self, port: PyPort) -> Self {
        PyContract(self.0.clone().output(port.0))
    }

    /// The contract with `param`.
    fn param(&self, param: PyParam) -> Self {
        PyContract(self.0.clone().param(param.0))
    }

    /// The contract accepting inputs of any name (a recorder, a viewer).
    fn any_inputs(&self) -> Self {
        PyContract(self.0.clone().any_inputs())
    }

    /// The contract accepting outputs of any name.
    fn any_outputs(&self) -> Self {
        PyContract(self.0.clone().any_outputs())
    }

    /// The node kind.
    #[getter]
    fn kind(&self) -> &str {
        &self.0.kind
    }

    /// The contract as `--contract` prints it (JSON).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string_pretty(&self.0).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    fn __repr__(&self) -> String {
        format!(
            "Contract({:?}, inputs={:?}, outputs={:?}, params={:?})",
            self.0.kind,
            self.0.inputs.iter().map(|p| &p.name).collect::<Vec<_>>(),
            self.0.outputs.iter().map(|p| &p.name).collect::<Vec<_>>(),
            self.0.params.iter().map(|p| &p.name).collect::<Vec<_>>(),
        )
    }
}

/// One input or output of a contract.
///
/// `dtype` is a dtype name or a list of the names allowed; `shape` a list of extents and
/// symbols (`[3, "H", "W"]`); `same_as` an input whose dtype and shape an output repeats;
/// `dtype_param` / `shape_param` the param that gives them. An input is required unless
/// `optional`.
#[pyclass(name = "Port", module = "gradeflow", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyPort(pub PortContract);

#[pymethods]
impl PyPort {
    #[new]
    #[pyo3(signature = (name, dtype=None, shape=None, *, optional=false, same_as=None, dtype_param=None, shape_param=None))]
    fn new(
        name: &str,
        dtype: Option<&Bound<'_, PyAny>>,
        shape: Option<Vec<Bound<'_, PyAny>>>,
        optional: bool,
        same_as: Option<&str>,
        dtype_param: Option<&str>,
        shape_param: Option<&str>,
    ) -> PyResult<Self> {
        let mut port = PortContract::new(name);
        if let Some(d) = dtype {
            port = match d.extract::<String>() {
                Ok(one) => port.dtype(parse_dtype(&one)?),
                Err(_) => {
                    let names: Vec<String> = d.extract().map_err(|_| {
                        PyTypeError::new_err("dtype is a dtype name or a list of them")
                    })?;
                    let set = names
                        .iter()
                        .map(|n| parse_dtype(n))
                        .collect::<PyResult<Vec<_>>>()?;
                    port.dtypes(&set)
                }
            };
        }
        if let Some(dims) = shape {
            let dims = dims
                .iter()
                .map(|d| match d.extract::<u64>() {
                    Ok(n) => Ok(Dim::Fixed(n)),
                    Err(_) => d.extract::<String>().map(Dim::Symbol).map_err(|_| {
                        PyTypeError::new_err("a shape's extents are integers or symbol names")
                    }),
                })
                .collect::<PyResult<Vec<_>>>()?;
            port = port.shape(dims);
        }
        if optional {
            port = port.optional();
        }
        if let Some(input) = same_as {
            port = port.same_as(input);
        }
        if let Some(p) = dtype_param {
            port = port.dtype_from_param(p);
        }
        if let Some(p) = shape_param {
            port = port.shape_from_param(p);
        }
        Ok(PyPort(port))
    }

    fn __repr__(&self) -> String {
        format!("Port({:?})", self.0.name)
    }
}

/// One param of a contract. Made by the constructor of its kind: `Param.float("gain",
/// default=1.0, help="…", min=0.0)`, `Param.int`, `Param.bool`, `Param.string(…,
/// one_of=[…])`, `Param.array`, `Param.table`, `Param.path`.
#[pyclass(name = "Param", module = "gradeflow", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyParam(pub ParamContract);

#[pymethods]
impl PyParam {
    /// An integer param.
    #[staticmethod]
    #[pyo3(signature = (name, **options))]
    fn int(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        build(ParamContract::of(name, ParamKind::Int), options)
    }

    /// A float param (integers are accepted).
    #[staticmethod]
    #[pyo3(signature = (name, **options))]
    fn float(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        build(ParamContract::of(name, ParamKind::Float), options)
    }

    /// A boolean param.
    #[staticmethod]
    #[pyo3(signature = (name, **options))]
    fn bool(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        build(ParamContract::of(name, ParamKind::Bool), options)
    }

    /// A string param, optionally `one_of` a set of choices.
    #[staticmethod]
    #[pyo3(signature = (name, **options))]
    fn string(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        build(ParamContract::of(name, ParamKind::String), options)
    }

    /// An array param; a range bounds every number in it.
    #[staticmethod]
    #[pyo3(signature = (name, **options))]
    fn array(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        build(ParamContract::of(name, ParamKind::Array), options)
    }

    /// A table param, read by the node itself.
    #[staticmethod]
    #[pyo3(signature = (name, **options))]
    fn table(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        build(ParamContract::of(name, ParamKind::Table), options)
    }

    /// A file that must exist, relative to the graph file (a model, say).
    #[staticmethod]
    #[pyo3(signature = (name, **options))]
    fn path(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        build(ParamContract::of(name, ParamKind::Path), options)
    }

    fn __repr__(&self) -> String {
        format!("Param({:?})", self.0.name)
    }
}

/// The options every param constructor takes: `default`, `help`, `required`, `min`,
/// `max`, `above`, `below`, `one_of` and `allow_non_finite`.
fn build(mut p: ParamContract, options: Option<&Bound<'_, PyDict>>) -> PyResult<PyParam> {
    let Some(options) = options else {
        return Ok(PyParam(p));
    };
    for (key, value) in options.iter() {
        let key: String = key.extract()?;
        let name = p.name.clone();
        let bad = |e: PyErr| PyValueError::new_err(format!("param {name:?}: {key}: {e}"));
        p = match key.as_str() {
            "default" => {
                let v: serde_json::Value = pythonize::depythonize(&value)
                    .map_err(|e| PyValueError::new_err(format!("param {name:?}: default: {e}")))?;
                p.default(v)
            }
            "help" => p.help(&value.extract::<String>().map_err(bad)?),
            "required" if value.extract::<bool>().map_err(bad)? => p.required(),
            "required" => p,
            "min" => p.min(value.extract().map_err(bad)?),
            "max" => p.max(value.extract().map_err(bad)?),
            "above" => p.above(value.extract().map_err(bad)?),
            "below" => p.below(value.extract().map_err(bad)?),
            "one_of" => {
                let choices: Vec<String> = value.extract().map_err(bad)?;
                let choices: Vec<&str> = choices.iter().map(String::as_str).collect();
                p.one_of(&choices)
            }
            "allow_non_finite" if value.extract::<bool>().map_err(bad)? => p.allow_non_finite(),
            "allow_non_finite" => p,
            other => {
                return Err(PyTypeError::new_err(format!(
                    "param {name:?}: unknown option {other:?} (default, help, required, min, max, \
                     above, below, one_of, allow_non_finite)"
                )));
            }
        };
    }
    Ok(PyParam(p))
}
