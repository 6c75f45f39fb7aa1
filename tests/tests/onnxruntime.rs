//! The learned nodes on the onnxruntime backend (`backend = "onnxruntime"`), with the library
//! core/python/install.sh puts in .venv: a real graph delivers every frame, and a bad backend
//! param fails the graph at once, naming the node and the param.

use gradeflow_onnx::onnxruntime::venv_library;
use gradeflow_tests::*;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

/// The wheel's library; without it the test fails, saying to run core/python/install.sh.
fn library() -> PathBuf {
    venv_library(&repo_root().join(".venv")).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_default_graph_on_onnxruntime_delivers_every_frame() {
    let _serial = serial();
    let s = Scratch::new("ort-default");
    let runtime = format!(
        "backend = \"onnxruntime\", onnxruntime_library = \"{}\"",
        library().display()
    );
    // All three learned nodes on onnxruntime; the rest as shipped.
    let mut text = default_graph();
    for params in [
        "radar_depth.onnx\"",
        "rgb_guidance.onnx\"",
        "models/grade-sim\", steps = 8",
    ] {
        let at = text
            .find(params)
            .unwrap_or_else(|| panic!("{params} in graph.toml"));
        text.insert_str(at + params.len(), &format!(", {runtime}"));
    }
    let graph = s.graph(&text);
    let mut run = start_run(&s, &graph, &["--frames", "10"]);
    assert!(
        wait_for(&mut run, Duration::from_secs(120)).success(),
        "{}",
        log(&s)
    );
    let summary = s.json("summary.json");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    // metrics publishes a document per scored frame.
    let scored = scored_by_metrics(&text, 10);
    for (id, frames) in [
        ("radar_depth", 10),
        ("rgb_guidance", 10),
        ("diffusion", 10),
        ("metrics", scored),
    ] {
        assert_eq!(
            count(&node(&summary, id)["frames"]),
            frames,
            "{id}: {summary}"
        );
        assert_eq!(count(&node(&summary, id)["dropped"]), 0, "{id}: {summary}");
    }
}

/// Synthetic spectra into radar_depth, with `params` for it.
fn radar_depth_graph(s: &Scratch, params: &str) -> PathBuf {
    s.graph(&format!(
        r#"[graph]
name = "{{name}}"
[[node]]
id = "spectrum"
exec = "gradeflow-synth"
params = {{ shape = [64, 2, 8, 256, 2], rate_hz = 20.0 }}
[node.outputs.tensor]
dtype = "f32"
shape = [64, 2, 8, 256, 2]
[[node]]
id = "radar_depth"
exec = "gradeflow-radar-depth"
inputs = {{ spectrum = "spectrum/tensor" }}
params = {{ model = "{{repo}}/models/grade-sim/radar_depth.onnx", {params} }}
restart = {{ policy = "on-failure", max_restarts = 5 }}
[node.outputs.depth]
dtype = "f32"
shape = [128, 256]
[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = {{ depth = "radar_depth/depth" }}
"#
    ))
}

/// `gradeflow check` (which asks the node's validation) with `$ORT_DYLIB_PATH` unset.
fn check(graph: &std::path::Path) -> (bool, String) {
    let out = Command::new(bin("gradeflow"))
        .arg("check")
        .arg(graph)
        .env_remove("ORT_DYLIB_PATH")
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn check_refuses_bad_backend_params_naming_the_node_and_the_param() {
    let s = Scratch::new("ort-check");
    let cases = [
        (
            "backend = \"onnx\"",
            "node.radar_depth.params.backend",
            "onnxruntime",
        ),
        (
            "backend = \"onnxruntime\"",
            "node.radar_depth.params.onnxruntime_library",
            "ORT_DYLIB_PATH",
        ),
        (
            "backend = \"onnxruntime\", onnxruntime_library = \"no-such.so\"",
            "node.radar_depth.params.onnxruntime_library",
            "no-such.so",
        ),
        (
            "device = \"cuda\"",
            "node.radar_depth.params.device",
            "needs backend = \"onnxruntime\"",
        ),
        ("device = \"gpu\"", "node.radar_depth.params.device", "auto"),
    ];
    let mut failures = vec![];
    for (params, key, expect) in cases {
        let (ok, stderr) = check(&radar_depth_graph(&s, params));
        if ok || !stderr.contains(key) || !stderr.contains(expect) || stderr.contains("panicked") {
            failures.push(format!("{params}: want {key} … {expect}, got:\n{stderr}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let (ok, stderr) = check(&radar_depth_graph(
        &s,
        &format!(
            "backend = \"onnxruntime\", onnxruntime_library = \"{}\"",
            library().display()
        ),
    ));
    assert!(ok, "the wheel's library passes: {stderr}");
}

#[test]
fn a_library_that_is_not_onnxruntime_fails_the_graph_at_once_and_is_never_restarted() {
    let _serial = serial();
    let s = Scratch::new("ort-foreign");
    let foreign = library().with_file_name("libonnxruntime_providers_shared.so");
    let graph = radar_depth_graph(
        &s,
        &format!(
            "backend = \"onnxruntime\", onnxruntime_library = \"{}\"",
            foreign.display()
        ),
    );
    let t = Instant::now();
    let mut run = start_run(&s, &graph, &["--duration", "20s"]);
    let status = wait_for(&mut run, Duration::from_secs(15));
    let log = log(&s);
    assert!(!status.success(), "{log}");
    assert!(t.elapsed() < Duration::from_secs(5), "{log}");
    assert!(!log.contains("restarting radar_depth"), "{log}");
    assert!(
        log.contains("radar_depth")
            && log.contains("onnxruntime_library")
            && log.contains("does not export `OrtGetApiBase`")
            && log.contains("pip install onnxruntime==1.31.1"),
        "{log}"
    );
}
