//! Both backends against PyTorch on every shipped model, the distilled ones included: the
//! export's fixed inputs through tract and through onnxruntime must each reproduce PyTorch's
//! outputs to 1e-4 of their largest magnitude, and agree with each other to the same.
//! onnxruntime is the library core/python/install.sh puts in .venv; without it these tests
//! fail, saying so.

use gradeflow_onnx::onnxruntime::{Device, OnnxRuntime, venv_library};
use gradeflow_onnx::parity::{read_inputs, read_npy};
use gradeflow_onnx::{Backend, Model};
use std::path::{Path, PathBuf};

const MODELS: [&str; 7] = [
    "radar_depth",
    "rgb_guidance",
    "vae_encoder",
    "vae_decoder",
    "unet",
    "rgb_depth",
    "refiner",
];

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/grade-sim")
}

/// [`MODELS`] and the distilled models shipped beside them: the students
/// (`unet_<N>step.onnx`) and the distilled autoencoder (`vae_*_fast.onnx`).
fn shipped() -> Vec<String> {
    let mut distilled: Vec<String> = std::fs::read_dir(models())
        .unwrap()
        .filter_map(|f| {
            let name = f.unwrap().file_name().into_string().ok()?;
            let stem = name.strip_suffix(".onnx")?;
            let student = stem
                .strip_prefix("unet_")
                .and_then(|s| s.strip_suffix("step"))
                .is_some_and(|steps| steps.parse::<usize>().is_ok());
            let fast_autoencoder = stem.starts_with("vae_") && stem.ends_with("_fast");
            (student || fast_autoencoder).then(|| stem.to_string())
        })
        .collect();
    distilled.sort();
    MODELS
        .iter()
        .map(|m| m.to_string())
        .chain(distilled)
        .collect()
}

/// The wheel's library in the repository's .venv.
fn library() -> PathBuf {
    venv_library(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv"))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn onnxruntime() -> Backend {
    Backend::OnnxRuntime(OnnxRuntime::load(&library(), Device::Cpu, 1).unwrap())
}

/// The largest |a − b| over the largest |want|.
fn relative(got: &[f32], want: &[f32]) -> f32 {
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
    let worst = got
        .iter()
        .zip(want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    worst / scale
}

/// Every output of `name` on `backend`, for the parity inputs, in the model's order.
fn outputs(name: &str, backend: &Backend) -> Vec<Vec<f32>> {
    let mut model = Model::load(&models().join(format!("{name}.onnx")), backend).unwrap();
    let inputs = read_inputs(&model, &models().join("parity").join(name)).unwrap();
    let feed: Vec<&[f32]> = inputs.iter().map(Vec::as_slice).collect();
    let got = model.run(&feed).unwrap();
    assert_eq!(got.len(), model.outputs().len());
    got
}

#[test]
fn both_backends_reproduce_pytorch_and_each_other_on_every_shipped_model() {
    let ort = onnxruntime();
    for name in shipped() {
        let name = name.as_str();
        let tract = outputs(name, &Backend::Tract);
        let onnxruntime = outputs(name, &ort);
        let specs = Model::load(&models().join(format!("{name}.onnx")), &Backend::Tract)
            .unwrap()
            .outputs()
            .to_vec();
        for ((spec, t), o) in specs.iter().zip(&tract).zip(&onnxruntime) {
            let want = read_npy(
                &models()
                    .join("parity")
                    .join(name)
                    .join(format!("out.{}.npy", spec.name)),
            )
            .unwrap();
            for (backend, got) in [("tract", t), ("onnxruntime", o)] {
                let r = relative(got, &want);
                assert!(
                    r <= 1e-4,
                    "{name}/{}: {backend} vs torch {r} relative",
                    spec.name
                );
            }
            let r = relative(t, o);
            assert!(
                r <= 1e-4,
                "{name}/{}: tract vs onnxruntime {r} relative",
                spec.name
            );
        }
    }
}

#[test]
fn a_library_that_is_not_onnxruntime_is_refused_with_how_to_get_it() {
    // The wheel's other library: a real shared object, without onnxruntime's API.
    let foreign = library().with_file_name("libonnxruntime_providers_shared.so");
    assert!(foreign.is_file(), "{}", foreign.display());
    let err = OnnxRuntime::load(&foreign, Device::Cpu, 1).err().unwrap();
    assert!(
        err.contains("does not export `OrtGetApiBase`")
            && err.contains("pip install onnxruntime==1.31.1"),
        "{err}"
    );
    let err = OnnxRuntime::load(Path::new("/no/such/libonnxruntime.so"), Device::Cpu, 1)
        .err()
        .unwrap();
    assert!(
        err.contains("no such file") && err.contains("core/python/install.sh"),
        "{err}"
    );
}

#[test]
fn cuda_on_a_library_without_it_fails_instead_of_running_on_the_cpu() {
    // The CPU wheel has no CUDA execution provider: asked for, it must not fall back.
    let cuda = Backend::OnnxRuntime(OnnxRuntime::load(&library(), Device::Cuda, 1).unwrap());
    let err = Model::load(&models().join("radar_depth.onnx"), &cuda)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("radar_depth.onnx") && err.contains("device = \"cuda\": cannot register"),
        "{err}"
    );
    // `auto` runs on the CPU then, and says so in the log.
    let auto = Backend::OnnxRuntime(OnnxRuntime::load(&library(), Device::Auto, 1).unwrap());
    assert!(Model::load(&models().join("radar_depth.onnx"), &auto).is_ok());
}

#[test]
fn a_model_that_breaks_the_contract_is_named_with_its_tensor() {
    let root = models();
    let model = Model::load(&root.join("vae_decoder.onnx"), &Backend::Tract).unwrap();
    // The decoder where the encoder belongs: no `depth` input.
    let err = model
        .expect_input("depth", &[Some(1), Some(1), None, None])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("vae_decoder.onnx")
            && err.contains("no input `depth`")
            && err.contains("`latent`"),
        "{err}"
    );
    let err = model
        .expect_input("latent", &[Some(1), Some(8), None, None])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("input `latent` is [1, 4, 16, 32]") && err.contains("[1, 8, _, _]"),
        "{err}"
    );
    let missing = Model::load(&root.join("no-such.onnx"), &Backend::Tract)
        .err()
        .unwrap()
        .to_string();
    assert!(missing.contains("no-such.onnx"), "{missing}");
}
