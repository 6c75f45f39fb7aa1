//! The node in real graphs: `gradeflow-synth` (a raw c32 frame) → `gradeflow-fft` →
//! `gradeflow-sink`, run by the real `gradeflow run` over iceoryx2.
//!
//! The binaries come from the target directory of this test (`target/<profile>/`), so the
//! workspace must be built first: `cargo build --release --workspace` (the README's test
//! command does).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};

/// Graphs run one at a time: on a 2-core machine, two at once would only slow each other.
static SERIAL: Mutex<()> = Mutex::new(());

fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: build the workspace first (cargo build --release --workspace)",
        path.display()
    );
    path
}

/// A scratch directory with `graph.toml` (`{name}` → a graph name no other run uses, `{dir}`
/// → the directory).
fn scratch(graph: &str) -> (tempfile::TempDir, PathBuf) {
    static N: AtomicU32 = AtomicU32::new(0);
    let dir = tempfile::tempdir().expect("tempdir");
    let name = format!(
        "fft-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    );
    let text = graph
        .replace("{name}", &name)
        .replace("{dir}", &dir.path().display().to_string());
    let path = dir.path().join("graph.toml");
    std::fs::write(&path, text).expect("write graph");
    (dir, path)
}

fn run(graph: &Path, summary: &Path) -> Output {
    Command::new(bin("gradeflow"))
        .arg("run")
        .arg(graph)
        .args(["--frames", "20", "--status-every", "0", "--summary"])
        .arg(summary)
        .stdin(Stdio::null())
        .output()
        .expect("start gradeflow run")
}

fn log(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn graph(fft_params: &str, spectrum_shape: &str) -> String {
    format!(
        r#"
[graph]
name = "{{name}}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = {{ rate_hz = 200.0, dtype = "c32", shape = [64, 3, 4, 256] }}
[node.outputs.tensor]
dtype = "c32"
shape = [64, 3, 4, 256]

[[node]]
id = "fft"
exec = "gradeflow-fft"
params = {{ {fft_params} }}
inputs = {{ raw = "src/tensor" }}
[node.outputs.spectrum]
dtype = "f32"
shape = {spectrum_shape}

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = {{ report = "{{dir}}/report.json" }}
inputs = {{ spectrum = "fft/spectrum" }}
"#
    )
}

fn u(v: &serde_json::Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not an integer: {v}"))
}

#[test]
fn synth_fft_sink_moves_20_frames_without_loss() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, path) = scratch(&graph(
        r#"magnitude = "sqrt", angle_window = true"#,
        r#"["D", 2, 8, "R", 2]"#,
    ));
    let check = Command::new(bin("gradeflow"))
        .arg("check")
        .arg(&path)
        .output()
        .expect("gradeflow check");
    assert!(check.status.success(), "check failed: {}", log(&check));

    let summary_path = dir.path().join("summary.json");
    let out = run(&path, &summary_path);
    assert!(out.status.success(), "run failed: {}", log(&out));
    let read = |file: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(dir.path().join(file))
            .unwrap_or_else(|e| panic!("{file}: {e}; log: {}", log(&out)));
        serde_json::from_str(&text).expect("JSON")
    };
    let summary = read("summary.json");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    for id in ["src", "fft", "sink"] {
        let node = &summary["nodes"][id];
        assert_eq!(u(&node["frames"]), 20, "{id}: {summary}");
        assert_eq!(u(&node["dropped"]), 0, "{id}: {summary}");
    }
    let report = read("report.json");
    let spectrum = &report["inputs"]["spectrum"];
    assert_eq!(u(&spectrum["frames"]), 20, "{report}");
    assert_eq!(
        (u(&spectrum["first_frame"]), u(&spectrum["last_frame"])),
        (0, 19)
    );
    assert_eq!(
        u(&spectrum["gaps"]) + u(&spectrum["repeats"]),
        0,
        "{report}"
    );
}

#[test]
fn declared_output_that_params_contradict_is_a_clear_error() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // Azimuth padded to 16, but the graph declares 8 azimuth bins.
    let (dir, path) = scratch(&graph("azimuth_size = 16", "[64, 2, 8, 256, 2]"));
    let out = run(&path, &dir.path().join("summary.json"));
    assert!(!out.status.success(), "run should fail: {}", log(&out));
    let text = log(&out);
    assert!(
        text.contains(r#"output "spectrum" is declared [64, 2, 8, 256, 2]"#)
            && text.contains("[64, 2, 16, 256, 2]"),
        "{text}"
    );
}

#[test]
fn contract_lists_ports_and_params() {
    let out = Command::new(bin("gradeflow-fft"))
        .arg("--contract")
        .output()
        .expect("gradeflow-fft --contract");
    assert!(out.status.success());
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON contract");
    assert_eq!(c["kind"], "gradeflow-fft");
    assert_eq!(c["inputs"][0]["name"], "raw");
    assert_eq!(c["inputs"][0]["dtype"], "c32");
    assert_eq!(c["outputs"][0]["name"], "spectrum");
    let params: Vec<&str> = c["params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    let want = [
        "range_window",
        "doppler_window",
        "angle_window",
        "range_size",
        "doppler_size",
        "elevation_size",
        "azimuth_size",
        "magnitude",
        "scale",
    ];
    assert_eq!(params, want);
}
