//! ONNX models for gradeflow's learned nodes, run on tract or, optionally, onnxruntime.
//!
//! A [`ModelFile`] is a model parsed and typed (every input and output gets a concrete name
//! and shape); nodes check it against their contract with [`Interface::expect_input`] /
//! [`Interface::expect_output`], in `gradeflow check` (`--validate`) and again at start, so
//! a model that does not fit the graph is refused before the first frame, naming the file
//! and the tensor. tract's reading is the contract check for both backends, so checking a
//! graph needs no onnxruntime. At start the file becomes a runnable [`Model`] on the
//! node's [`Backend`] (its [`BackendParams`]): tract's optimised plan, or an onnxruntime
//! session on the same file; [`Model::run`] is the same for both.

#![warn(missing_docs)]

mod backend;
mod dense_depth;
pub mod onnxruntime;
pub mod parity;

pub use backend::{Backend, BackendParams, LIBRARY_ENV};
pub use dense_depth::{DenseDepthOutput, depth_per_frame};

use gradeflow_core::contract::{Part, Refusal};
use std::fmt;
use std::path::{Path, PathBuf};
use tract_onnx::prelude::*;

/// Why a model file cannot be read, typed, optimised or run; it names the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct OnnxError {
    /// The model file.
    pub path: PathBuf,
    /// What went wrong, naming the tensor where one is at fault.
    pub message: String,
}

/// A float32 input or output of a model, with its ONNX name and concrete shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    /// The tensor's name in the ONNX graph.
    pub name: String,
    /// Its extents, all concrete once the model is typed.
    pub shape: Vec<usize>,
}

/// In a running node, a model that fails stops the node with a model error; a model that
/// does not fit the graph is refused before, by the node's validation hook.
impl From<OnnxError> for gradeflow_core::Error {
    fn from(e: OnnxError) -> Self {
        gradeflow_core::Error::Failed {
            kind: gradeflow_core::error::ErrorKind::Model,
            doing: "the model failed".into(),
            source: Some(e.into()),
        }
    }
}

impl OnnxError {
    /// The error as a refusal of the param that names the model file.
    pub fn refusal(&self, param: &str) -> Refusal {
        Refusal::param(param, self.to_string())
    }
}

impl TensorSpec {
    /// Elements in the tensor (the product of its extents).
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the tensor has no elements (some extent is 0).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A tensor as one part of a flat tensor that several are packed into.
impl From<&TensorSpec> for Part {
    fn from(s: &TensorSpec) -> Part {
        Part {
            name: s.name.clone(),
            shape: s.shape.clone(),
        }
    }
}

impl fmt::Display for TensorSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}` {:?}", self.name, self.shape)
    }
}

/// A model's inputs and outputs, and the file they come from.
pub struct Interface {
    path: PathBuf,
    inputs: Vec<TensorSpec>,
    outputs: Vec<TensorSpec>,
}

/// A model file parsed and typed, not yet optimised: enough to check it against a contract,
/// fast enough for `gradeflow check` (see [`ModelFile::read`]).
pub struct ModelFile {
    interface: Interface,
    typed: TypedModel,
}

/// A model ready to run.
pub struct Model {
    interface: Interface,
    engine: Engine,
}

/// What runs a [`Model`].
enum Engine {
    Tract(TypedSimpleState),
    OnnxRuntime(onnxruntime::Runner),
}

impl std::ops::Deref for ModelFile {
    type Target = Interface;
    fn deref(&self) -> &Interface {
        &self.interface
    }
}

impl std::ops::Deref for Model {
    type Target = Interface;
    fn deref(&self) -> &Interface {
        &self.interface
    }
}

impl ModelFile {
    /// Parse and type an ONNX file at batch 1. Every input and output must be float32 with a
    /// known shape once the batch is set (see [`ModelFile::read_at_batch`]). A truncated or
    /// non-ONNX file fails here.
    pub fn read(path: &Path) -> Result<ModelFile, OnnxError> {
        Self::read_at_batch(path, 1)
    }

    /// Parse and type an ONNX file; a model exported with one symbolic axis (its batch, an
    /// ONNX `dim_param`) is typed with it set to `batch`. A model with static shapes keeps
    /// them whatever `batch` is: the caller's contract check sees which it got.
    pub fn read_at_batch(path: &Path, batch: usize) -> Result<ModelFile, OnnxError> {
        let fail = |message: String| OnnxError {
            path: path.to_path_buf(),
            message,
        };
        let typed = tract_onnx::onnx()
            .model_for_path(path)
            .and_then(|m| m.into_typed())
            .map_err(|e| fail(format!("cannot load the model: {e:#}")))?;
        let typed = set_batch(typed, batch).map_err(fail)?;
        let spec = |outlet: OutletId, name: String| -> Result<TensorSpec, OnnxError> {
            let fact = typed
                .outlet_fact(outlet)
                .map_err(|e| fail(format!("`{name}`: {e}")))?;
            if fact.datum_type != f32::datum_type() {
                return Err(fail(format!(
                    "`{name}` is {:?}; the contract wants float32",
                    fact.datum_type
                )));
            }
            let shape = fact.shape.as_concrete().ok_or_else(|| {
                fail(format!(
                    "`{name}` has a symbolic shape {:?} beyond the batch; export it with static shapes",
                    fact.shape
                ))
            })?;
            Ok(TensorSpec {
                name,
                shape: shape.to_vec(),
            })
        };
        let inputs = typed
            .input_outlets()
            .map_err(|e| fail(e.to_string()))?
            .iter()
            .map(|&o| spec(o, typed.node(o.node).name.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        let outputs = typed
            .output_outlets()
            .map_err(|e| fail(e.to_string()))?
            .iter()
            .map(|&o| {
                let name = typed
                    .outlet_label(o)
                    .map_or_else(|| typed.node(o.node).name.clone(), str::to_string);
                spec(o, name)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ModelFile {
            interface: Interface {
                path: path.to_path_buf(),
                inputs,
                outputs,
            },
            typed,
        })
    }

    /// Make the model runnable on `backend` (the slow part of loading): tract optimises
    /// the typed model; onnxruntime makes a session from the same file.
    pub fn into_model(self, backend: &Backend) -> Result<Model, OnnxError> {
        let engine = match backend {
            Backend::Tract => self
                .typed
                .into_optimized()
                .and_then(|m| m.into_runnable())
                .and_then(|plan| plan.spawn())
                .map(Engine::Tract)
                .map_err(|e| {
                    self.interface
                        .error(format!("cannot optimise the model: {e:#}"))
                })?,
            Backend::OnnxRuntime(runtime) => runtime
                .session(&self.interface.path)
                .map(|s| Engine::OnnxRuntime(onnxruntime::Runner(s)))
                .map_err(|e| {
                    self.interface
                        .error(format!("onnxruntime cannot load the model: {e}"))
                })?,
        };
        Ok(Model {
            interface: self.interface,
            engine,
        })
    }
}

/// `typed` with the one symbol of its inputs' shapes (the batch) set to `batch`; unchanged
/// if the inputs have none.
fn set_batch(typed: TypedModel, batch: usize) -> Result<TypedModel, String> {
    let mut symbols = std::collections::HashSet::new();
    for &outlet in typed.input_outlets().map_err(|e| e.to_string())? {
        let fact = typed.outlet_fact(outlet).map_err(|e| e.to_string())?;
        symbols.extend(fact.shape.iter().flat_map(|d| d.symbols()));
    }
    let symbol = match Vec::from_iter(symbols).as_slice() {
        [] => return Ok(typed),
        [symbol] => symbol.clone(),
        more => {
            return Err(format!(
                "its inputs have symbolic axes {more:?}; only one, the batch, may be symbolic"
            ));
        }
    };
    let batch_value = std::collections::HashMap::from([(symbol.clone(), TDim::Val(batch as i64))]);
    typed
        .set_symbols(&batch_value)
        .map_err(|e| format!("cannot set the batch `{symbol}` to {batch}: {e:#}"))
}

impl Model {
    /// Read, type and make runnable an ONNX file ([`ModelFile::read`], then
    /// [`ModelFile::into_model`]).
    pub fn load(path: &Path, backend: &Backend) -> Result<Model, OnnxError> {
        ModelFile::read(path)?.into_model(backend)
    }
}

impl Interface {
    /// The model file the interface was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The model's inputs, in the ONNX graph's order.
    pub fn inputs(&self) -> &[TensorSpec] {
        &self.inputs
    }

    /// The model's outputs, in the ONNX graph's order.
    pub fn outputs(&self) -> &[TensorSpec] {
        &self.outputs
    }

    /// The input called `name`, which must have `shape` (`None` = any extent on that axis).
    pub fn expect_input(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<&TensorSpec, OnnxError> {
        self.expect("input", &self.inputs, name, shape)
    }

    /// The output called `name`, which must have `shape` (`None` = any extent on that axis).
    pub fn expect_output(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<&TensorSpec, OnnxError> {
        self.expect("output", &self.outputs, name, shape)
    }

    fn expect<'a>(
        &self,
        kind: &str,
        specs: &'a [TensorSpec],
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<&'a TensorSpec, OnnxError> {
        let listed = || {
            specs
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let spec = specs.iter().find(|s| s.name == name).ok_or_else(|| {
            self.error(format!(
                "has no {kind} `{name}` (its {kind}s: {})",
                listed()
            ))
        })?;
        let fits = spec.shape.len() == shape.len()
            && spec
                .shape
                .iter()
                .zip(shape)
                .all(|(&d, want)| want.is_none_or(|w| w == d));
        if !fits {
            let want: Vec<String> = shape
                .iter()
                .map(|d| d.map_or("_".into(), |d| d.to_string()))
                .collect();
            return Err(self.error(format!(
                "{kind} `{name}` is {:?}; the contract wants [{}]",
                spec.shape,
                want.join(", ")
            )));
        }
        Ok(spec)
    }

    /// An error about this model, naming its file.
    pub fn error(&self, message: String) -> OnnxError {
        OnnxError {
            path: self.path.clone(),
            message,
        }
    }
}

impl Model {
    /// Run on one float32 buffer per input, in the model's input order; returns the outputs
    /// in the model's output order.
    pub fn run(&mut self, inputs: &[&[f32]]) -> Result<Vec<Vec<f32>>, OnnxError> {
        if inputs.len() != self.inputs.len() {
            return Err(self.error(format!(
                "given {} inputs, the model has {}",
                inputs.len(),
                self.inputs.len()
            )));
        }
        let interface = &self.interface;
        match &mut self.engine {
            Engine::Tract(state) => run_tract(interface, state, inputs),
            Engine::OnnxRuntime(runner) => runner
                .run(&interface.inputs, inputs, &interface.outputs)
                .map_err(|e| interface.error(e)),
        }
    }
}

fn run_tract(
    interface: &Interface,
    state: &mut TypedSimpleState,
    inputs: &[&[f32]],
) -> Result<Vec<Vec<f32>>, OnnxError> {
    let mut feed = TVec::new();
    for (spec, data) in interface.inputs.iter().zip(inputs) {
        let t = Tensor::from_shape(&spec.shape, data)
            .map_err(|e| interface.error(format!("input {spec}: {e}")))?;
        feed.push(t.into_tvalue());
    }
    let out = state
        .run(feed)
        .map_err(|e| interface.error(format!("inference failed: {e:#}")))?;
    // A tract tensor is dense: one copy of its slice, not an element-wise walk of an
    // n-dimensional view (which was a fifth of a small model's run).
    out.iter()
        .map(|t| {
            t.try_as_plain_ram()
                .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
                .map_err(|e| interface.error(format!("output: {e}")))
        })
        .collect()
}
