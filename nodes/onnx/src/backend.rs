//! Which runtime runs a learned node's models: tract, built in and the default, or
//! onnxruntime, a shared library loaded at start (docs/models.md, "Backends"). The params are
//! declared once here and flattened into every learned node's params
//! (`#[param(flatten)] runtime: BackendParams`).

use crate::onnxruntime::{Device, OnnxRuntime};
use gradeflow_core::contract::Refusal;
use gradeflow_core::params::Params;
use std::path::PathBuf;

/// The environment variable ort itself reads for the library, used when the param is empty.
pub const LIBRARY_ENV: &str = "ORT_DYLIB_PATH";

/// The learned nodes' runtime params.
#[derive(Params, Debug, Clone)]
pub struct BackendParams {
    /// the runtime that runs the node's models: tract (built in) or onnxruntime (its shared
    /// library, see docs/models.md)
    #[param(default = "tract", one_of = ["tract", "onnxruntime"])]
    pub backend: String,
    /// onnxruntime's shared library, libonnxruntime.so.1.31.x (`pip install
    /// onnxruntime==1.31.1` puts it in site-packages/onnxruntime/capi/); empty =
    /// $ORT_DYLIB_PATH
    #[param(path)]
    pub onnxruntime_library: Option<PathBuf>,
    /// where onnxruntime runs the models: cpu; cuda (its CUDA execution provider, from
    /// onnxruntime-gpu, else the node fails); auto (cuda where it registers, else cpu, logged)
    #[param(default = "cpu", one_of = ["cpu", "cuda", "auto"])]
    pub device: String,
    /// threads onnxruntime runs one operator on (tract runs on one; a graph runs many nodes
    /// on few cores)
    #[param(default = 1, min = 1)]
    pub onnxruntime_threads: usize,
}

/// The runtime a node's models are made runnable on ([`crate::ModelFile::into_model`]).
#[derive(Clone)]
pub enum Backend {
    /// tract: pure Rust, one thread.
    Tract,
    /// onnxruntime, its library loaded and checked.
    OnnxRuntime(OnnxRuntime),
}

impl BackendParams {
    /// The backend the params ask for. For onnxruntime this finds its library (the param,
    /// else `$ORT_DYLIB_PATH`) and loads it, so that a missing, foreign or too old library is
    /// refused before the first frame, naming the param.
    pub fn resolve(&self) -> Result<Backend, Refusal> {
        let device = match self.device.as_str() {
            "cpu" => Device::Cpu,
            "cuda" => Device::Cuda,
            _ => Device::Auto,
        };
        if self.backend == "tract" {
            if device != Device::Cpu {
                return Err(Refusal::param(
                    "device",
                    format!(
                        "device = \"{}\" needs backend = \"onnxruntime\"; tract runs on the CPU",
                        self.device
                    ),
                ));
            }
            if self.onnxruntime_threads != 1 {
                return Err(Refusal::param(
                    "onnxruntime_threads",
                    "applies to backend = \"onnxruntime\"; tract runs on one thread",
                ));
            }
            return Ok(Backend::Tract);
        }
        let env = std::env::var_os(LIBRARY_ENV).filter(|v| !v.is_empty());
        let (library, named_by) = match (&self.onnxruntime_library, env) {
            (Some(path), _) => (path.clone(), "the param".to_string()),
            (None, Some(path)) => (PathBuf::from(path), format!("${LIBRARY_ENV}")),
            (None, None) => {
                return Err(Refusal::param(
                    "onnxruntime_library",
                    format!(
                        "backend = \"onnxruntime\" needs onnxruntime's shared library: set this \
                         param or ${LIBRARY_ENV} to it. {}",
                        crate::onnxruntime::HOW_TO_GET
                    ),
                ));
            }
        };
        OnnxRuntime::load(&library, device, self.onnxruntime_threads)
            .map(Backend::OnnxRuntime)
            .map_err(|e| {
                Refusal::param(
                    "onnxruntime_library",
                    format!("{} (from {named_by}): {e}", library.display()),
                )
            })
    }
}
