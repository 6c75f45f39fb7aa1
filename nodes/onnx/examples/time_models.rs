//! Time every model of a model set on both backends in one process, on its parity inputs,
//! one thread each, and print a Markdown table with the tract / onnxruntime ratio per model
//! (`tools/bench/tract_vs_ort.sh` runs it). The two backends alternate in rounds, so a change
//! in the machine's load touches both alike.
//!
//! ```text
//! cargo build --release --workspace --example time_models
//! target/release/examples/time_models [models/grade-sim] [runs] [libonnxruntime.so]
//! ```
//!
//! The library defaults to the one core/python/install.sh puts in .venv.

use gradeflow_onnx::onnxruntime::{Device, OnnxRuntime, venv_library};
use gradeflow_onnx::parity::read_inputs;
use gradeflow_onnx::{Backend, Model};
use std::path::PathBuf;
use std::time::Instant;

/// Runs per round: short enough that rounds interleave, long enough to time.
const ROUND: usize = 10;

fn main() {
    let mut args = std::env::args().skip(1);
    let root = PathBuf::from(args.next().unwrap_or("models/grade-sim".into()));
    let runs: usize = args.next().map_or(200, |s| s.parse().expect("runs"));
    let library = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| venv_library(&PathBuf::from(".venv")).unwrap_or_else(|e| panic!("{e}")));
    let ort = OnnxRuntime::load(&library, Device::Cpu, 1).unwrap_or_else(|e| panic!("{e}"));
    let backends = [
        ("tract", Backend::Tract),
        ("onnxruntime", Backend::OnnxRuntime(ort)),
    ];
    let mut names: Vec<String> = std::fs::read_dir(root.join("parity"))
        .expect("parity directory")
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    println!("one thread each, batch 1, {runs} runs per backend in rounds of {ROUND}, interleaved");
    println!(
        "| model | tract median (ms) | tract p90 | onnxruntime median (ms) | ort p90 | tract / ort |"
    );
    println!("|---|---:|---:|---:|---:|---:|");
    for name in names {
        let path = root.join(format!("{name}.onnx"));
        let mut models: Vec<Model> = backends
            .iter()
            .map(|(_, b)| Model::load(&path, b).expect("model"))
            .collect();
        let inputs = read_inputs(&models[0], &root.join("parity").join(&name)).expect("inputs");
        let feed: Vec<&[f32]> = inputs.iter().map(Vec::as_slice).collect();
        for model in &mut models {
            for _ in 0..ROUND {
                model.run(&feed).expect("run");
            }
        }
        let mut ms = vec![Vec::with_capacity(runs); models.len()];
        for _ in 0..runs.div_ceil(ROUND) {
            for (model, ms) in models.iter_mut().zip(&mut ms) {
                for _ in 0..ROUND {
                    let t = Instant::now();
                    std::hint::black_box(model.run(&feed).expect("run"));
                    ms.push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
        }
        let [(t50, t90), (o50, o90)] = [0, 1].map(|i| {
            let ms = &mut ms[i];
            ms.sort_by(f64::total_cmp);
            let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
            (q(0.5), q(0.9))
        });
        println!(
            "| {name} | {t50:.2} | {t90:.2} | {o50:.2} | {o90:.2} | {:.2} |",
            t50 / o50
        );
    }
}
