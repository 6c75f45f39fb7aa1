//! The onnxruntime backend: the shared library the PyPI wheel ships, opened at start with
//! ort's `load-dynamic` (nothing is downloaded at build or run time), and one session per
//! model on it.

use crate::TensorSpec;
use ort::environment::Environment;
use ort::ep;
use ort::session::{Session, SessionInputValue};
use ort::value::TensorRef;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};

/// How to get the library this ort (2.0.0-rc.15, onnxruntime's API 1.31) needs.
pub const HOW_TO_GET: &str = "`pip install onnxruntime==1.31.1` (or onnxruntime-gpu==1.31.1 \
     for CUDA) ships it as site-packages/onnxruntime/capi/libonnxruntime.so.1.31.1; \
     core/python/install.sh installs it into .venv";

/// Where onnxruntime runs a model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// Its CPU execution provider.
    Cpu,
    /// Its CUDA execution provider; a session fails if that cannot be registered.
    Cuda,
    /// CUDA where it registers, else the CPU; the log says which.
    Auto,
}

/// The loaded library, with what a node asked of it.
#[derive(Clone)]
pub struct OnnxRuntime {
    env: Environment,
    device: Device,
    threads: usize,
}

/// The library a process opened, and its one environment: ort allows one of each per
/// process, so a second node in the same process (the tests) shares them.
static LOADED: Mutex<Option<(PathBuf, Environment)>> = Mutex::new(None);

impl OnnxRuntime {
    /// Open `library` (once per process) and check that it is onnxruntime, at least the
    /// version ort needs; the error says why not and how to get the right one.
    pub fn load(library: &Path, device: Device, threads: usize) -> Result<OnnxRuntime, String> {
        // Absolute: ort would otherwise look next to the executable first.
        let library = std::path::absolute(library).map_err(|e| e.to_string())?;
        if !library.is_file() {
            return Err(format!("no such file; {HOW_TO_GET}"));
        }
        let mut loaded = LOADED.lock().unwrap_or_else(PoisonError::into_inner);
        let env = match &*loaded {
            Some((path, env)) if *path == library => env.clone(),
            Some((path, _)) => {
                return Err(format!(
                    "this process has already opened onnxruntime from {}; one library per process",
                    path.display()
                ));
            }
            None => {
                // ort's own check: it opens the file, finds `OrtGetApiBase` and refuses a
                // version older than its API.
                let env = ort::init_from(&library)
                    .map_err(|e| format!("{e}; {HOW_TO_GET}"))?
                    .with_name("gradeflow")
                    .build()
                    .map_err(|e| e.to_string())?;
                tracing::info!("onnxruntime from {}: {}", library.display(), ort::info());
                *loaded = Some((library, env.clone()));
                env
            }
        };
        Ok(OnnxRuntime {
            env,
            device,
            threads,
        })
    }

    /// A session on the model file `path`, on the asked device and thread count.
    pub(crate) fn session(&self, path: &Path) -> Result<Session, String> {
        let text = |e: ort::Error<_>| e.to_string();
        let builder = Session::builder(&self.env)
            .map_err(|e| e.to_string())?
            .with_intra_threads(self.threads)
            .map_err(text)?
            .with_inter_threads(1)
            .map_err(text)?;
        let cuda = || [ep::CUDA::default().build().error_on_failure()];
        let mut builder = match self.device {
            Device::Cpu => builder,
            Device::Cuda => builder.with_execution_providers(cuda()).map_err(|e| {
                format!(
                    "device = \"cuda\": cannot register onnxruntime's CUDA execution provider \
                     (it needs onnxruntime-gpu and a CUDA GPU): {e}"
                )
            })?,
            Device::Auto => match builder.with_execution_providers(cuda()) {
                Ok(builder) => {
                    tracing::info!("{}: onnxruntime runs it with CUDA", path.display());
                    builder
                }
                Err(e) => {
                    tracing::warn!(
                        "{}: onnxruntime runs it on the CPU (device = \"auto\"; no CUDA: {e})",
                        path.display()
                    );
                    e.recover()
                }
            },
        };
        builder.commit_from_file(path).map_err(|e| e.to_string())
    }
}

/// One model's session, fed and read by the names tract gave its tensors.
pub(crate) struct Runner(pub(crate) Session);

impl Runner {
    /// Run on one buffer per input (`inputs` in the order of `specs`), fed by name; the
    /// outputs in the order of `outputs`.
    pub(crate) fn run(
        &mut self,
        specs: &[TensorSpec],
        inputs: &[&[f32]],
        outputs: &[TensorSpec],
    ) -> Result<Vec<Vec<f32>>, String> {
        let feed = specs
            .iter()
            .zip(inputs)
            .map(|(spec, data)| {
                TensorRef::from_array_view((spec.shape.as_slice(), *data))
                    .map(|t| (spec.name.as_str(), SessionInputValue::from(t)))
                    .map_err(|e| format!("input {spec}: {e}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let got = self
            .0
            .run(feed)
            .map_err(|e| format!("inference failed: {e}"))?;
        outputs
            .iter()
            .map(|spec| {
                let value = got
                    .get(&spec.name)
                    .ok_or_else(|| format!("onnxruntime gave no output {spec}"))?;
                let (_, data) = value
                    .try_extract_tensor::<f32>()
                    .map_err(|e| format!("output {spec}: {e}"))?;
                Ok(data.to_vec())
            })
            .collect()
    }
}

/// The library the PyPI wheel installed into the virtual environment `venv`
/// (`lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*`), where the tests and
/// the timing example find it; the error says how to install it.
pub fn venv_library(venv: &Path) -> Result<PathBuf, String> {
    let missing = || {
        format!(
            "no onnxruntime library in {}: run core/python/install.sh ({HOW_TO_GET})",
            venv.display()
        )
    };
    let lib = venv.join("lib");
    let entries = std::fs::read_dir(&lib).map_err(|_| missing())?;
    entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("python3"))
        .filter_map(|e| {
            let capi = e.path().join("site-packages/onnxruntime/capi");
            std::fs::read_dir(capi).ok()
        })
        .flat_map(|dir| dir.flatten())
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("libonnxruntime.so"))
        })
        .ok_or_else(missing)
}
