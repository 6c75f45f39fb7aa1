//! Python nodes (the `gradeflow` package, core/python) in real graphs: real node processes
//! over real iceoryx2, a Python node between Rust nodes and as a source.
//!
//! Needs the package installed (`core/python/install.sh`, part of the README's test
//! command); `GRADEFLOW_PYTHON` names another interpreter that has it.

use gradeflow_tests::*;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

/// `text` as the scratch graph, with `{python}` the interpreter and `{py}` the test nodes'
/// directory (tests/python).
fn graph(s: &Scratch, text: &str) -> PathBuf {
    let text = text
        .replace("{python}", &python().display().to_string())
        .replace(
            "{py}",
            &repo_root().join("tests/python").display().to_string(),
        );
    s.graph(&text)
}

/// synth → relay.py → sink, with `relay` params and restart policy as given.
fn relay_graph(s: &Scratch, shape: &str, rate_hz: f64, relay: &str, restart: &str) -> PathBuf {
    graph(
        s,
        &format!(
            r#"
[graph]
name = "{{name}}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = {{ rate_hz = {rate_hz}, dtype = "f32", shape = {shape} }}
[node.outputs.tensor]
dtype = "f32"
shape = {shape}

[[node]]
id = "relay"
exec = "{{py}}/relay.py"
python = "{{python}}"
restart = {restart}
params = {relay}
inputs = {{ x = "src/tensor" }}
[node.outputs.y]
dtype = "f32"
shape = {shape}

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = {{ verify = true, report = "{{dir}}/report.json" }}
inputs = {{ x = "relay/y" }}
"#
        ),
    )
}

/// Every edge of the run summary balances.
fn assert_balanced(summary: &serde_json::Value) {
    for e in summary["edges"].as_array().expect("edges") {
        assert_edge_balances(e, "edge");
    }
}

#[test]
fn python_nodes_between_rust_nodes_move_1000_frames_without_loss() {
    let _serial = serial();
    let s = Scratch::new("py-lossless");
    // Two Python relays, one filling a loaned sample in place and one publishing a copy.
    let g = graph(
        &s,
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 1000.0, dtype = "f32", shape = [64, 256] }
[node.outputs.tensor]
dtype = "f32"
shape = [64, 256]

[[node]]
id = "loan"
exec = "{py}/relay.py"
python = "{python}"
params = { mode = "loan", report = "{dir}/loan.json" }
inputs = { x = "src/tensor" }
[node.outputs.y]
dtype = "f32"
shape = [64, 256]

[[node]]
id = "copy"
exec = "{py}/relay.py"
python = "{python}"
params = { mode = "publish" }
inputs = { x = "loan/y" }
[node.outputs.y]
dtype = "f32"
shape = [64, 256]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { verify = true, report = "{dir}/report.json" }
inputs = { x = { from = "copy/y", queue = 2 } }
"#,
    );
    let mut run = start_run(&s, &g, &["--frames", "1000"]);
    let status = wait_for(&mut run, Duration::from_secs(120));
    assert!(status.success(), "run failed: {}", log(&s));
    let report = s.json("report.json");
    let x = &report["inputs"]["x"];
    assert_eq!(count(&x["frames"]), 1000, "{report}\n{}", log(&s));
    assert_eq!(
        (count(&x["first_frame"]), count(&x["last_frame"])),
        (0, 999)
    );
    // Verified against the synth's pattern: the payload crossed both Python nodes intact.
    assert_eq!(
        count(&x["gaps"]) + count(&x["repeats"]) + count(&x["corrupt"]),
        0,
        "{report}"
    );
    assert_eq!(count(&s.json("loan.json")["frames"]), 1000);
    let summary = s.json("summary.json");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    assert_balanced(&summary);
    let edges = summary["edges"].as_array().expect("edges");
    assert_eq!(edges.len(), 3, "{summary}");
    for e in edges {
        assert_eq!(count(&e["delivered"]), 1000, "{e}");
    }
}

#[test]
fn a_python_node_reads_and_writes_16_mib_tensors_in_shared_memory_without_a_copy() {
    let _serial = serial();
    let s = Scratch::new("py-zero-copy");
    // 1024 × 4096 f32 = 16 MiB.
    let g = relay_graph(
        &s,
        "[1024, 4096]",
        20.0,
        r#"{ report = "{dir}/relay.json" }"#,
        r#"{ policy = "never" }"#,
    );
    let mut run = start_run(&s, &g, &["--frames", "10"]);
    let status = wait_for(&mut run, Duration::from_secs(60));
    assert!(status.success(), "run failed: {}", log(&s));
    let relay = s.json("relay.json");
    let first = &relay["first"];
    assert_eq!(count(&first["bytes"]), 16 << 20, "{relay}");
    // The numpy arrays' data lie in iceoryx2's shared-memory segments: the input is the
    // producer's sample itself, the output the sample the consumer reads.
    for side in ["input", "output"] {
        let mapping = first[side]
            .as_str()
            .unwrap_or_else(|| panic!("{side}: {relay}"));
        assert!(
            mapping.starts_with("/dev/shm/") && mapping.contains("iox2"),
            "{side} array is not in an iceoryx2 segment: {mapping:?}"
        );
    }
    assert_ne!(first["input"], first["output"], "{relay}");
    assert_eq!(
        first["input_writeable"], false,
        "inputs are read-only views: {relay}"
    );
    assert_eq!(
        first["input_owns_data"], false,
        "a view, not a copy: {relay}"
    );
    let report = s.json("report.json");
    assert_eq!(count(&report["inputs"]["x"]["frames"]), 10, "{report}");
    assert_eq!(count(&report["inputs"]["x"]["corrupt"]), 0, "{report}");
}

#[test]
fn publishing_the_wrong_dtype_or_shape_fails_the_node_naming_the_port() {
    let _serial = serial();
    for (wrong, message) in [
        (
            "dtype",
            r#"output "y" is declared f32 but the array is float64"#,
        ),
        (
            "shape",
            r#"output "y": shape [16383] does not fit the declared f32[64, 256]"#,
        ),
    ] {
        let s = Scratch::new("py-contract");
        let g = relay_graph(
            &s,
            "[64, 256]",
            100.0,
            &format!(r#"{{ wrong = "{wrong}" }}"#),
            r#"{ policy = "on-failure", max_restarts = 3 }"#,
        );
        let mut run = start_run(&s, &g, &["--frames", "50"]);
        let status = wait_for(&mut run, Duration::from_secs(60));
        let text = log(&s);
        assert!(!status.success(), "{wrong}: the run should fail: {text}");
        assert!(text.contains(message), "{wrong}: {text}");
        // The traceback points at the publish in the node's script.
        assert!(text.contains("relay.py"), "{wrong}: {text}");
        // A contract error is a configuration error: the node is not restarted into it.
        let summary = s.json("summary.json");
        assert_eq!(
            count(&summary["nodes"]["relay"]["restarts"]),
            0,
            "{wrong}: {summary}"
        );
        assert!(
            summary["outcome"].as_str().unwrap_or("").contains("relay"),
            "{wrong}: the failure names the node: {summary}"
        );
    }
}

#[test]
fn a_node_that_keeps_its_input_views_fails_saying_to_copy_them() {
    let _serial = serial();
    let s = Scratch::new("py-hoard");
    let g = relay_graph(
        &s,
        "[64, 256]",
        100.0,
        "{ hoard = true }",
        r#"{ policy = "never" }"#,
    );
    let mut run = start_run(&s, &g, &["--frames", "100"]);
    let status = wait_for(&mut run, Duration::from_secs(60));
    let text = log(&s);
    assert!(!status.success(), "{text}");
    assert!(
        text.contains("keeps received tensors beyond their frame") && text.contains(".copy()"),
        "{text}"
    );
}

#[test]
fn a_python_exception_fails_the_node_with_its_traceback_and_the_restart_policy_applies() {
    let _serial = serial();
    // The first incarnation raises at frame 20; its restart runs to the end.
    let s = Scratch::new("py-exception");
    let g = relay_graph(
        &s,
        "[64, 256]",
        100.0,
        r#"{ fail_at = 20, report = "{dir}/relay.json" }"#,
        r#"{ policy = "on-failure", backoff_ms = 50 }"#,
    );
    let mut run = start_run(&s, &g, &["--frames", "100"]);
    let status = wait_for(&mut run, Duration::from_secs(60));
    let text = log(&s);
    assert!(status.success(), "restarted, the graph completes: {text}");
    assert_eq!(
        text.matches("Traceback (most recent call last):").count(),
        1,
        "{text}"
    );
    assert!(
        text.contains("ValueError: relay was told to fail at frame 20"),
        "{text}"
    );
    assert!(
        text.contains("in body"),
        "the traceback names the function: {text}"
    );
    let summary = s.json("summary.json");
    assert_eq!(
        count(&summary["nodes"]["relay"]["restarts"]),
        1,
        "{summary}"
    );
    assert_eq!(
        count(&s.json("relay.json")["epoch"]),
        1,
        "the restart finished"
    );
    assert_balanced(&summary);
    let report = s.json("report.json");
    assert_eq!(count(&report["inputs"]["x"]["last_frame"]), 99, "{report}");

    // Every incarnation raises: the budget runs out, the graph fails naming the node, and
    // the traceback is shown once, not once per restart.
    let s = Scratch::new("py-exception-budget");
    let g = relay_graph(
        &s,
        "[64, 256]",
        100.0,
        r#"{ fail_at = 5, fail_epochs = 100 }"#,
        r#"{ policy = "on-failure", max_restarts = 2, backoff_ms = 20 }"#,
    );
    let mut run = start_run(&s, &g, &["--frames", "100"]);
    let status = wait_for(&mut run, Duration::from_secs(60));
    let text = log(&s);
    assert!(!status.success(), "{text}");
    assert_eq!(
        text.matches("Traceback (most recent call last):").count(),
        1,
        "{text}"
    );
    let summary = s.json("summary.json");
    assert_eq!(
        count(&summary["nodes"]["relay"]["restarts"]),
        2,
        "{summary}"
    );
    let outcome = summary["outcome"].as_str().unwrap_or("");
    assert!(
        outcome.contains("relay") && outcome.contains("ValueError"),
        "{summary}"
    );
}

#[test]
fn a_python_nodes_other_threads_run_while_it_waits_for_frames() {
    let _serial = serial();
    let s = Scratch::new("py-threads");
    let g = relay_graph(
        &s,
        "[64, 256]",
        20.0,
        r#"{ ticker = true, report = "{dir}/relay.json" }"#,
        r#"{ policy = "never" }"#,
    );
    let mut run = start_run(&s, &g, &["--frames", "40"]);
    let status = wait_for(&mut run, Duration::from_secs(60));
    assert!(status.success(), "{}", log(&s));
    let relay = s.json("relay.json");
    let per_s = relay["ticks"].as_f64().unwrap() / relay["seconds"].as_f64().unwrap();
    // A thread that sleeps 1 ms per tick makes several hundred a second. Were the GIL held
    // while the node waits 50 ms for each frame, it would tick about once a frame.
    assert!(per_s > 200.0, "{per_s:.0} ticks/s: {relay}");
}

#[test]
fn sigint_stops_a_graph_with_python_nodes() {
    let _serial = serial();
    let s = Scratch::new("py-sigint");
    let g = relay_graph(&s, "[64, 256]", 50.0, "{}", r#"{ policy = "never" }"#);
    let mut run = start_run(&s, &g, &[]);
    let sup = run.id();
    let relay = eventually(Duration::from_secs(10), "the Python node", || {
        node_pid(sup, "relay")
    });
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill(2) only sends a signal to our own child.
    unsafe { libc::kill(sup as i32, libc::SIGINT) };
    let t = Instant::now();
    let status = wait_for(&mut run, Duration::from_secs(15));
    assert!(status.success(), "{}", log(&s));
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "stopping took {:?}",
        t.elapsed()
    );
    let summary = s.json("summary.json");
    assert_eq!(
        summary["outcome"], "stopped: interrupted by signal",
        "{summary}"
    );
    assert!(count(&summary["nodes"]["relay"]["frames"]) > 0, "{summary}");
    assert!(
        !std::path::Path::new(&format!("/proc/{relay}")).exists(),
        "the Python node exited"
    );
}

#[test]
fn a_python_source_sends_its_frames_then_end_of_stream() {
    let _serial = serial();
    let s = Scratch::new("py-source");
    let g = graph(
        &s,
        r#"
[graph]
name = "{name}"

[[node]]
id = "count"
exec = "{py}/source.py"
python = "{python}"
params = { rate_hz = 500.0, n = 8 }
[node.outputs.count]
dtype = "u32"
shape = [8]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { report = "{dir}/report.json" }
inputs = { x = "count/count" }
"#,
    );
    let mut run = start_run(&s, &g, &["--frames", "200"]);
    // The run ends only if the source's end of stream reaches the sink.
    let status = wait_for(&mut run, Duration::from_secs(60));
    assert!(status.success(), "{}", log(&s));
    let report = s.json("report.json");
    let x = &report["inputs"]["x"];
    assert_eq!(count(&x["frames"]), 200, "{report}");
    assert_eq!(
        (count(&x["first_frame"]), count(&x["last_frame"])),
        (0, 199)
    );
    assert_eq!(count(&x["gaps"]), 0, "{report}");
    let summary = s.json("summary.json");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    assert_eq!(count(&summary["edges"][0]["delivered"]), 200, "{summary}");
}

#[test]
fn check_validates_python_nodes_against_their_contracts() {
    let s = Scratch::new("py-check");
    let check = |g: &PathBuf| {
        let out = Command::new(bin("gradeflow"))
            .arg("check")
            .arg(g)
            .output()
            .expect("gradeflow check");
        let text = String::from_utf8_lossy(&out.stdout).to_string()
            + &String::from_utf8_lossy(&out.stderr);
        (out.status.success(), text)
    };
    let good = relay_graph(&s, "[64, 256]", 10.0, r#"{ mode = "publish" }"#, "{}");
    let (ok, text) = check(&good);
    assert!(ok, "{text}");
    // A param outside the contract's choices, at its file, line and key.
    let bad = relay_graph(&s, "[64, 256]", 10.0, r#"{ mode = "telepathy" }"#, "{}");
    let (ok, text) = check(&bad);
    assert!(!ok, "{text}");
    assert!(text.contains("node.relay.params.mode"), "{text}");
    assert!(text.contains("graph.toml:"), "{text}");
    // An unknown param.
    let bad = relay_graph(&s, "[64, 256]", 10.0, r#"{ speed = 2 }"#, "{}");
    let (ok, text) = check(&bad);
    assert!(!ok && text.contains("node.relay.params.speed"), "{text}");
    // An output the contract does not have.
    let text = std::fs::read_to_string(&good)
        .unwrap()
        .replace("[node.outputs.y]", "[node.outputs.z]")
        .replace("relay/y", "relay/z");
    let bad = s.path("bad-output.toml");
    std::fs::write(&bad, text).unwrap();
    let (ok, text) = check(&bad);
    assert!(!ok && text.contains("node.relay.outputs.z"), "{text}");
    // An interpreter that is not there.
    let text = std::fs::read_to_string(&good)
        .unwrap()
        .replace(&python().display().to_string(), "/nonexistent/python");
    let bad = s.path("bad-python.toml");
    std::fs::write(&bad, text).unwrap();
    let (ok, text) = check(&bad);
    assert!(!ok && text.contains("python"), "{text}");
}

#[test]
fn the_python_packages_own_tests_pass() {
    let out = Command::new(python())
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(repo_root().join("core/python/tests"))
        .output()
        .expect("pytest");
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
