//! `gradeflow check` on malformed graph files: each must be rejected with a message naming
//! the file, the line and the key, and nothing may panic.
//!
//! Every file in `tests/graphs/bad/` states what it expects in its header comments
//! (`# expect: …`, `# key: …`) and marks the offending line with `# <- error`.

use gradeflow_tests::{bin, repo_root};
use std::path::{Path, PathBuf};
use std::process::Command;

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
        let out = Command::new(bin("gradeflow"))
            .arg("check")
            .arg(file)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let location = format!("{}:{line}:", file.display());
        let problems: Vec<&str> = [
            (out.status.code() != Some(1)).then_some("exit code is not 1"),
            stderr.contains("panicked").then_some("it panicked"),
            (!stderr.contains(&location)).then_some("wrong or missing file:line"),
            (!stderr.contains(&format!("`{key}`"))).then_some("key not named"),
            (!stderr.contains(&expect)).then_some("message not as expected"),
        ]
        .into_iter()
        .flatten()
        .collect();
        if !problems.is_empty() {
            failures.push(format!(
                "{}: {} (want {location} `{key}` {expect:?})\n  got: {stderr}",
                file.display(),
                problems.join(", ")
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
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
fn a_node_started_by_hand_without_a_graph_says_how() {
    let out = Command::new(bin("gradeflow-sink"))
        .env_remove("GRADEFLOW_GRAPH")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pass --graph FILE"));
}
