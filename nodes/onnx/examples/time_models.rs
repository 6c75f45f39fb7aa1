//! Time every model of a model set in tract on one thread, on its parity inputs, and print
//! JSON `{model: {median_ms, p90_ms}}` — the tract half of `tools/bench/tract_vs_ort.sh`.
//!
//! ```text
//! cargo build --release --workspace --example time_models
//! target/release/examples/time_models models/grade-sim [runs]
//! ```

use gradeflow_onnx::Model;
use gradeflow_onnx::parity::read_inputs;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let root = std::path::PathBuf::from(args.next().unwrap_or("models/grade-sim".into()));
    let runs: usize = args.next().map_or(200, |s| s.parse().expect("runs"));
    let mut report = serde_json::Map::new();
    let mut names: Vec<String> = std::fs::read_dir(root.join("parity"))
        .expect("parity directory")
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    for name in names {
        let mut model = Model::load(&root.join(format!("{name}.onnx"))).expect("model");
        let inputs = read_inputs(&model, &root.join("parity").join(&name)).expect("inputs");
        let feed: Vec<&[f32]> = inputs.iter().map(Vec::as_slice).collect();
        for _ in 0..10 {
            model.run(&feed).expect("run");
        }
        let mut ms: Vec<f64> = (0..runs)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(model.run(&feed).expect("run"));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
        report.insert(
            name,
            serde_json::json!({ "median_ms": q(0.5), "p90_ms": q(0.9) }),
        );
    }
    println!("{}", serde_json::Value::Object(report));
}
