//! `gradeflow check` on malformed graph files: each must be rejected with a message naming
//! the file, the line and the key, and nothing may panic.
//!
//! Every file in `tests/graphs/bad/` states what it expects in its header comments
//! (`# expect: …`, `# key: …`) and marks the offending line with `# <- error`. Malformed
//! model files are made here at run time from the shipped ones.

use gradeflow_tests::{Scratch, bin, repo_root, serial};
use prost::Message;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use tract_onnx::pb::{ModelProto, NodeProto, TensorProto};

fn bad_graphs() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/bad");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tests/graphs/bad")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

fn header(text: &str, field: &str) -> String {
    text.lines()
        .find_map(|l| l.strip_prefix(&format!("# {field}: ")))
        .unwrap_or_else(|| panic!("missing `# {field}:` header"))
        .to_string()
}

#[test]
fn every_malformed_graph_is_rejected_with_file_line_and_key() {
    let files = bad_graphs();
    assert!(files.len() >= 15, "only {} malformed graphs", files.len());
    let mut failures = vec![];
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let expect = header(&text, "expect");
        let key = header(&text, "key");
        let line = text
            .lines()
            .position(|l| l.contains("# <- error"))
            .unwrap_or_else(|| panic!("{}: no `# <- error` marker", file.display()))
            + 1;
        if let Err(problems) = rejected_as(file, &check(file), line, &key, &expect) {
            failures.push(problems);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn check(graph: &Path) -> Output {
    Command::new(bin("gradeflow"))
        .arg("check")
        .arg(graph)
        .output()
        .unwrap()
}

/// Whether `gradeflow check` refused `file` at `line` naming `key` with `expect`.
fn rejected_as(
    file: &Path,
    out: &Output,
    line: usize,
    key: &str,
    expect: &str,
) -> Result<(), String> {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let location = format!("{}:{line}:", file.display());
    let problems: Vec<&str> = [
        (out.status.code() != Some(1)).then_some("exit code is not 1"),
        stderr.contains("panicked").then_some("it panicked"),
        (!stderr.contains(&location)).then_some("wrong or missing file:line"),
        (!stderr.contains(&format!("`{key}`"))).then_some("key not named"),
        (!stderr.contains(expect)).then_some("message not as expected"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if problems.is_empty() {
        return Ok(());
    }
    Err(format!(
        "{}: {} (want {location} `{key}` {expect:?})\n  got: {stderr}",
        file.display(),
        problems.join(", ")
    ))
}

/// The 1-based line of `text` marked `# <- error`.
fn marked_line(text: &str) -> usize {
    text.lines()
        .position(|l| l.contains("# <- error"))
        .expect("a `# <- error` marker")
        + 1
}

fn shipped_model(name: &str) -> ModelProto {
    let bytes = std::fs::read(repo_root().join("models/grade-sim").join(name)).unwrap();
    ModelProto::decode(bytes.as_slice()).unwrap()
}

/// `radar_depth.onnx` with its input `spectrum` renamed `radar`.
fn renamed_input() -> Vec<u8> {
    let mut m = shipped_model("radar_depth.onnx");
    let g = m.graph.as_mut().unwrap();
    let rename = |x: &mut String| {
        if x == "spectrum" {
            *x = "radar".into();
        }
    };
    g.input.iter_mut().for_each(|i| rename(&mut i.name));
    g.node
        .iter_mut()
        .for_each(|n| n.input.iter_mut().for_each(rename));
    m.encode_to_vec()
}

/// `radar_depth.onnx` with its `depth` reshaped to `[1, 128, 256]`: one axis short of the
/// contract's `[1, 1, H, W]`.
fn reshaped_output() -> Vec<u8> {
    let mut m = shipped_model("radar_depth.onnx");
    let g = m.graph.as_mut().unwrap();
    for n in &mut g.node {
        for x in &mut n.output {
            if x == "depth" {
                *x = "depth_4d".into();
            }
        }
    }
    g.initializer.push(TensorProto {
        name: "shape_3d".into(),
        dims: vec![3],
        data_type: 7, // INT64
        int64_data: vec![1, 128, 256],
        ..Default::default()
    });
    g.node.push(NodeProto {
        name: "reshape_3d".into(),
        op_type: "Reshape".into(),
        input: vec!["depth_4d".into(), "shape_3d".into()],
        output: vec!["depth".into()],
        ..Default::default()
    });
    // The declared type of `depth` was the 4-D one; tract infers the new one.
    g.value_info.retain(|v| v.name != "depth");
    for o in &mut g.output {
        if o.name == "depth" {
            o.r#type = None;
        }
    }
    m.encode_to_vec()
}

const RADAR_DEPTH_GRAPH: &str = r#"[graph]
name = "{name}"
[[node]]
id = "spectrum"
exec = "gradeflow-synth"
params = { shape = [64, 2, 8, 256, 2] }
[node.outputs.tensor]
dtype = "f32"
shape = [64, 2, 8, 256, 2]
[[node]]
id = "radar_depth"
exec = "gradeflow-radar-depth"
inputs = { spectrum = "spectrum/tensor" }
params = { model = "model.onnx" } # <- error
[node.outputs.depth]
dtype = "f32"
shape = [128, 256]
[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { depth = "radar_depth/depth" }
"#;

#[test]
fn bad_model_files_are_refused_by_check_at_their_param() {
    let _alone = serial();
    let shipped = std::fs::read(repo_root().join("models/grade-sim/radar_depth.onnx")).unwrap();
    let s = Scratch::new("bad-model");
    let graph = s.graph(RADAR_DEPTH_GRAPH);
    let line = marked_line(RADAR_DEPTH_GRAPH);
    // The shipped model passes, so each refusal below is the model's doing.
    std::fs::write(s.path("model.onnx"), &shipped).unwrap();
    let out = check(&graph);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let cases: [(&str, Vec<u8>, &str); 4] = [
        (
            "truncated",
            shipped[..shipped.len() / 2].to_vec(),
            "cannot load the model",
        ),
        (
            "not ONNX",
            b"this is not a model\n".to_vec(),
            "cannot load the model",
        ),
        (
            "wrong input name",
            renamed_input(),
            "has no input `spectrum`",
        ),
        (
            "wrong output shape",
            reshaped_output(),
            "output `depth` is [1, 128, 256]; the contract wants [1, 1, _, _]",
        ),
    ];
    let mut failures = vec![];
    for (what, bytes, expect) in cases {
        std::fs::write(s.path("model.onnx"), bytes).unwrap();
        let started = Instant::now();
        let out = check(&graph);
        let took = started.elapsed();
        if let Err(e) = rejected_as(&graph, &out, line, "node.radar_depth.params.model", expect) {
            failures.push(format!("{what}: {e}"));
        }
        assert!(
            took < Duration::from_secs(10),
            "{what}: check took {took:?}"
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));

    // The node refuses the same at start, through the same validation.
    std::fs::write(s.path("model.onnx"), &shipped[..100]).unwrap();
    let out = Command::new(bin("gradeflow-radar-depth"))
        .args([
            "--graph".as_ref(),
            graph.as_os_str(),
            "--node".as_ref(),
            "radar_depth".as_ref(),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("cannot load the model"), "{stderr}");
}

const GUIDED_GRAPH: &str = r#"[graph]
name = "{name}"
[[node]]
id = "camera"
exec = "gradeflow-synth"
params = { dtype = "u8", shape = [128, 256, 3] }
[node.outputs.tensor]
dtype = "u8"
shape = [128, 256, 3]
[[node]]
id = "radar"
exec = "gradeflow-synth"
params = { shape = [128, 256] }
[node.outputs.tensor]
dtype = "f32"
shape = [128, 256]
[[node]]
id = "rgb_guidance"
exec = "gradeflow-rgb-guidance"
params = { model = "rgb_guidance.onnx" }
inputs = { rgb = "camera/tensor" }
[node.outputs.features]
dtype = "f32"
shape = [12288]
[[node]]
id = "diffusion"
exec = "gradeflow-diffusion"
params = { models = "{models}" }
inputs = { radar_depth = "radar/tensor", guidance = "rgb_guidance/features" } # <- error
[node.outputs.depth]
dtype = "f32"
shape = [128, 256]
[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { depth = "diffusion/depth" }
"#;

#[test]
fn guidance_packed_in_another_order_than_the_unet_takes_is_refused() {
    let _alone = serial();
    let models = repo_root().join("models/grade-sim");
    let text = GUIDED_GRAPH.replace("{models}", &models.display().to_string());
    let s = Scratch::new("guidance-order");
    let graph = s.graph(&text);
    let shipped = std::fs::read(models.join("rgb_guidance.onnx")).unwrap();
    std::fs::write(s.path("rgb_guidance.onnx"), &shipped).unwrap();
    let out = check(&graph);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // Same tensors, same total length, two of them swapped.
    let mut m = ModelProto::decode(shipped.as_slice()).unwrap();
    let outputs = &mut m.graph.as_mut().unwrap().output;
    assert!(
        outputs.len() >= 2,
        "the shipped model has several guidance outputs"
    );
    outputs.swap(0, 1);
    std::fs::write(s.path("rgb_guidance.onnx"), m.encode_to_vec()).unwrap();
    let out = check(&graph);
    rejected_as(
        &graph,
        &out,
        marked_line(&text),
        "node.diffusion.inputs.guidance",
        "part 0 differs",
    )
    .unwrap();

    // At start, the diffusion node asks its producer the same question.
    let out = Command::new(bin("gradeflow-diffusion"))
        .args([
            "--graph".as_ref(),
            graph.as_os_str(),
            "--node".as_ref(),
            "diffusion".as_ref(),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("part 0 differs"), "{stderr}");
}

#[test]
fn a_node_refuses_at_start_the_params_check_refuses() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/bad/nan_rate.toml");
    let out = Command::new(bin("gradeflow-synth"))
        .args([
            "--graph".as_ref(),
            file.as_os_str(),
            "--node".as_ref(),
            "src".as_ref(),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // A configuration error: the supervisor never restarts it.
    assert_eq!(out.status.code(), Some(78), "{stderr}");
    assert!(stderr.contains("must be a finite number"), "{stderr}");
}

/// A chain of 20,000 nodes: a tick, passthroughs, a sink.
fn long_chain(nodes: usize) -> String {
    let mut text = String::from(
        "[graph]\nname = \"{name}\"\n[[node]]\nid = \"n0\"\nexec = \"gradeflow-tick\"\n\
         [node.outputs.tick]\ndtype = \"u64\"\nshape = [1]\n",
    );
    for i in 1..nodes - 1 {
        let from = if i == 1 {
            "n0/tick".to_string()
        } else {
            format!("n{}/out", i - 1)
        };
        text += &format!(
            "[[node]]\nid = \"n{i}\"\nexec = \"gradeflow-passthrough\"\n\
             inputs = {{ in = \"{from}\" }}\n[node.outputs.out]\ndtype = \"u64\"\nshape = [1]\n"
        );
    }
    text += &format!(
        "[[node]]\nid = \"n{}\"\nexec = \"gradeflow-sink\"\ninputs = {{ x = \"n{}/out\" }}\n",
        nodes - 1,
        nodes - 2
    );
    text
}

#[test]
fn a_20000_node_graph_checks_in_under_a_second() {
    let s = Scratch::new("big");
    let graph = s.graph(&long_chain(20_000));
    // Timed alone (the model tests load models on the same cores), best of three.
    let _alone = serial();
    let mut best = Duration::MAX;
    for _ in 0..3 {
        let started = Instant::now();
        let out = check(&graph);
        best = best.min(started.elapsed());
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("20000 nodes"), "{stdout}");
    }
    eprintln!("gradeflow check on 20,000 nodes: {best:?} (best of 3)");
    assert!(best < Duration::from_secs(1), "took {best:?}");
}

#[test]
fn shipped_graphs_pass_the_check() {
    let root = repo_root();
    for file in ["graph.toml", "tests/graphs/good/all_features.toml"] {
        let out = Command::new(bin("gradeflow"))
            .arg("check")
            .arg(root.join(file))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn graph_prints_dot_with_every_edge() {
    let root = repo_root();
    let out = Command::new(bin("gradeflow"))
        .arg("graph")
        .arg(root.join("tests/graphs/good/all_features.toml"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let dot = String::from_utf8(out.stdout).unwrap();
    assert!(dot.starts_with("digraph"));
    assert_eq!(dot.matches(" -> ").count(), 4, "{dot}");
    assert!(
        dot.contains("style=dashed"),
        "latest-only edges are dashed: {dot}"
    );
}

#[test]
fn nodes_describe_their_contract() {
    for node in [
        "gradeflow-tick",
        "gradeflow-synth",
        "gradeflow-sink",
        "gradeflow-passthrough",
    ] {
        let out = Command::new(bin(node)).arg("--contract").output().unwrap();
        assert!(out.status.success(), "{node}");
        let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(c["kind"], node);
    }
}

#[test]
fn a_reader_that_closes_early_does_not_crash_a_node_answering_contract() {
    // The reading end is closed before the node writes: every write meets EPIPE.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(bin("gradeflow-tick"))
        .arg("--contract")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_node_started_by_hand_without_a_graph_says_how() {
    let out = Command::new(bin("gradeflow-sink"))
        .env_remove("GRADEFLOW_GRAPH")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pass --graph FILE"));
}
