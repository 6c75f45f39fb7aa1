//! The node in real graphs: `gradeflow-synth` (a raw c32 frame) → `gradeflow-fft` →
//! `gradeflow-sink`, run by the real `gradeflow run` over iceoryx2.
//!
//! The binaries come from the target directory of this test (`target/<profile>/`), so the
//! workspace must be built first: `cargo build --release --workspace` (the README's test
//! command does).

use gradeflow_tests::{Scratch, bin, log, serial, start_run, wait_for};
use std::process::Command;
use std::time::Duration;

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
    let _serial = serial();
    let s = Scratch::new("fft");
    let path = s.graph(&graph(
        r#"magnitude = "sqrt", angle_window = true"#,
        r#"["D", 2, 8, "R", 2]"#,
    ));
    let check = Command::new(bin("gradeflow"))
        .arg("check")
        .arg(&path)
        .output()
        .expect("gradeflow check");
    assert!(
        check.status.success(),
        "check failed: {}",
        String::from_utf8_lossy(&check.stderr)
    );
    let mut run = start_run(&s, &path, &["--frames", "20"]);
    assert!(
        wait_for(&mut run, Duration::from_secs(30)).success(),
        "run failed: {}",
        log(&s)
    );
    let summary = s.json("summary.json");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    for id in ["src", "fft", "sink"] {
        let node = &summary["nodes"][id];
        assert_eq!(u(&node["frames"]), 20, "{id}: {summary}");
        assert_eq!(u(&node["dropped"]), 0, "{id}: {summary}");
    }
    let report = s.json("report.json");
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
    let _serial = serial();
    // Azimuth padded to 16, but the graph declares 8 azimuth bins.
    let s = Scratch::new("fft-bad");
    let path = s.graph(&graph("azimuth_size = 16", "[64, 2, 8, 256, 2]"));
    let mut run = start_run(&s, &path, &["--frames", "20"]);
    assert!(
        !wait_for(&mut run, Duration::from_secs(30)).success(),
        "run should fail: {}",
        log(&s)
    );
    let text = log(&s);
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
