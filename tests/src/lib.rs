//! Helpers for the cross-process integration tests in `tests/tests/`: they start the real
//! `gradeflow` binary and real node processes, talking over real iceoryx2 shared memory.
//!
//! The binaries must be built first (`cargo build --release --workspace`), which the
//! README's test command does.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Serialises the tests that run whole graphs: on a 2-core machine, several graphs at
/// once would turn their timing assertions into a measure of the machine's load.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A workspace binary from the same target directory as the running test.
pub fn bin(name: &str) -> PathBuf {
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

/// The repository root (graph.toml, models/, zenoh/).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the repository")
        .to_path_buf()
}

/// The Python interpreter with the gradeflow package installed (`core/python/install.sh`,
/// which the README's test command runs): `$GRADEFLOW_PYTHON`, else `.venv/bin/python`.
pub fn python() -> PathBuf {
    let path = std::env::var_os("GRADEFLOW_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv/bin/python"));
    let ok = Command::new(&path)
        .args(["-c", "import gradeflow"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "{} cannot import gradeflow: install the Python package first (core/python/install.sh)",
        path.display()
    );
    path
}

/// The shipped default graph (`graph.toml`) as a test graph: named `{name}` for
/// [`Scratch::graph`], its models found from the repository root.
pub fn default_graph() -> String {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("graph.toml")).expect("graph.toml");
    assert!(
        text.contains("name = \"default\""),
        "graph.toml's name changed"
    );
    text.replace("name = \"default\"", "name = \"{name}\"")
        .replace("\"models/", &format!("\"{}/models/", root.display()))
}

/// Node `id`'s entry in a run summary.
pub fn node<'a>(summary: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    &summary["nodes"][id]
}

/// How many of the frame ids `0..frames` the metrics node of `graph` (a graph file's text)
/// scores: the multiples of its `score_every` param (1 when the param is absent).
pub fn scored_by_metrics(graph: &str, frames: u64) -> u64 {
    let doc: toml::Table = graph.parse().expect("graph TOML");
    let every = doc["node"]
        .as_array()
        .into_iter()
        .flatten()
        .find(|n| n["id"].as_str() == Some("metrics"))
        .and_then(|n| n.get("params")?.get("score_every"))
        .map_or(1, |v| {
            v.as_integer().expect("score_every is an integer") as u64
        });
    (0..frames).filter(|f| f % every == 0).count() as u64
}

/// A count of a run summary or a report, panicking when it is not a non-negative integer.
pub fn count(v: &serde_json::Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not an integer: {v}"))
}

/// One edge `e` of a run summary balances: every frame published was received or is
/// accounted for by reason, and every frame received was settled, lost in a crash or is
/// still held. `context` starts the failure message.
pub fn assert_edge_balances(e: &serde_json::Value, context: &str) {
    let n = |k: &str| {
        e[k].as_u64()
            .unwrap_or_else(|| panic!("{context}: {k} in {e}"))
    };
    let settled: u64 = ["delivered", "stale", "unmatched", "expired", "malformed"]
        .iter()
        .map(|k| n(k))
        .sum();
    assert_eq!(
        n("received"),
        settled + n("lost_in_crash") + n("held"),
        "{context}: {e}"
    );
    assert_eq!(
        n("published"),
        n("received") + n("overflow") + n("missed"),
        "{context}: {e}"
    );
}

/// A free TCP port on loopback, for a server a test starts.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free loopback port")
        .port()
}

/// A graph name no other test (or test run) uses, so their shared memory never mixes.
pub fn unique_name(prefix: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A scratch directory holding a graph file; `{name}` and `{dir}` in the text are replaced.
pub struct Scratch {
    /// The directory, removed when the scratch is dropped.
    pub dir: tempfile::TempDir,
    /// The graph name to use ([`unique_name`]), which `{name}` stands for.
    pub name: String,
}

impl Scratch {
    /// A fresh directory and a graph name starting with `prefix`.
    pub fn new(prefix: &str) -> Scratch {
        Scratch {
            dir: tempfile::tempdir().expect("tempdir"),
            name: unique_name(prefix),
        }
    }

    /// `file` inside the scratch directory.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.path().join(file)
    }

    /// Write `text` as `graph.toml` in the directory, with `{name}`, `{dir}` and `{repo}`
    /// (the repository root) replaced, and return its path.
    pub fn graph(&self, text: &str) -> PathBuf {
        let text = text
            .replace("{name}", &self.name)
            .replace("{dir}", &self.dir.path().display().to_string())
            .replace("{repo}", &repo_root().display().to_string());
        let path = self.path("graph.toml");
        std::fs::write(&path, text).expect("write graph");
        path
    }

    /// Parse `file` in the scratch directory as JSON (a summary, a sink's report), panicking
    /// when it is missing or malformed.
    pub fn json(&self, file: &str) -> serde_json::Value {
        let text = std::fs::read_to_string(self.path(file))
            .unwrap_or_else(|e| panic!("cannot read {file}: {e}"));
        serde_json::from_str(&text).expect("valid JSON")
    }
}

/// `gradeflow run GRAPH ARGS…` with logs captured to `run.log` in the scratch dir.
pub fn start_run(s: &Scratch, graph: &Path, args: &[&str]) -> Child {
    start_run_with_env(s, graph, args, &[])
}

/// [`start_run`] with `env` set for the run and the nodes it starts.
pub fn start_run_with_env(s: &Scratch, graph: &Path, args: &[&str], env: &[(&str, &str)]) -> Child {
    let log = std::fs::File::create(s.path("run.log")).expect("log file");
    Command::new(bin("gradeflow"))
        .envs(env.iter().copied())
        .arg("run")
        .arg(graph)
        .args(["--summary"])
        .arg(s.path("summary.json"))
        .args(["--status-every", "0"])
        .args(args)
        .stdin(Stdio::null())
        .stdout(log.try_clone().expect("dup log"))
        .stderr(log)
        .spawn()
        .expect("start gradeflow run")
}

/// Wait for a child, killing it (and failing) after `timeout`.
pub fn wait_for(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("process did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// What [`start_run`] logged so far (`run.log`; empty before it exists).
pub fn log(s: &Scratch) -> String {
    std::fs::read_to_string(s.path("run.log")).unwrap_or_default()
}

/// Pid of the node process `node_id` started by supervisor `parent`, read from /proc.
pub fn node_pid(parent: u32, node_id: &str) -> Option<u32> {
    let want = format!("GRADEFLOW_NODE={node_id}");
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let ppid = stat
            .rfind(')')
            .and_then(|i| stat[i + 2..].split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid != Some(parent) {
            continue;
        }
        let env = std::fs::read(format!("/proc/{pid}/environ")).unwrap_or_default();
        if env.split(|b| *b == 0).any(|v| v == want.as_bytes()) {
            return Some(pid);
        }
    }
    None
}

/// Poll `f` until it returns `Some`, or fail after `timeout`.
pub fn eventually<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}
