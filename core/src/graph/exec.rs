//! Node executables: where they are, and what they answer when asked about a graph
//! without running it (`--contract`, `--validate`).

use super::{Graph, NodeSpec};
use crate::contract::{Contract, Validation};
use std::fmt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// What starts a node: an executable, or a script and the interpreter that runs it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Program {
    /// The executable: the node's binary, or the script's interpreter.
    pub exe: PathBuf,
    /// The script the interpreter runs, the first argument; `None` for a binary.
    pub script: Option<PathBuf>,
}

impl Program {
    /// A command that starts the program, before any node arguments.
    pub fn command(&self) -> Command {
        let mut cmd = Command::new(&self.exe);
        if let Some(script) = &self.script {
            // Python buffers a pipe's output; a node's log lines must arrive as they happen.
            cmd.arg(script).env("PYTHONUNBUFFERED", "1");
        }
        cmd
    }
}

impl fmt::Display for Program {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.script {
            Some(script) => write!(f, "{} {}", self.exe.display(), script.display()),
            None => write!(f, "{}", self.exe.display()),
        }
    }
}

/// The environment variable naming the interpreter of Python nodes whose entry has no
/// `python` key.
pub const PYTHON_ENV: &str = "GRADEFLOW_PYTHON";

/// How `node` is started. A Python script (`exec` ending in `.py`) lives relative to the
/// graph file and runs under the node's `python`, else `$GRADEFLOW_PYTHON`, else
/// `$VIRTUAL_ENV/bin/python`, else `python3` on `PATH`. Anything else is an executable
/// (see [`resolve_exec`]).
pub fn resolve_program(graph: &Graph, node: &NodeSpec) -> Result<Program, String> {
    if !node.exec.ends_with(".py") {
        return resolve_exec(graph, &node.exec).map(|exe| Program { exe, script: None });
    }
    let script = graph.dir().join(&*node.exec);
    if !script.is_file() {
        return Err(format!("Python script {} not found", script.display()));
    }
    let exe = match node.python.as_deref() {
        Some(python) => {
            resolve_exec(graph, python).map_err(|e| format!("the node's python: {e}"))?
        }
        None => default_python()
            .map_err(|e| format!("{e}; set the node's `python` key or ${PYTHON_ENV}"))?,
    };
    Ok(Program {
        exe,
        script: Some(script),
    })
}

/// The interpreter of a Python node without a `python` key: `$GRADEFLOW_PYTHON`, else
/// `$VIRTUAL_ENV/bin/python`, else `python3` on `PATH`.
pub fn default_python() -> Result<PathBuf, String> {
    let named = |var: &str| std::env::var_os(var).filter(|v| !v.is_empty());
    if let Some(p) = named(PYTHON_ENV) {
        let p = PathBuf::from(p);
        return if is_executable(&p) {
            Ok(p)
        } else {
            Err(format!(
                "${PYTHON_ENV} = {} is not an executable",
                p.display()
            ))
        };
    }
    if let Some(venv) = named("VIRTUAL_ENV") {
        let p = PathBuf::from(venv).join("bin/python");
        if is_executable(&p) {
            return Ok(p);
        }
    }
    on_path("python3").ok_or_else(|| "no python3 on PATH".to_string())
}

/// The executable `name` in the first directory of `PATH` that has one.
pub fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| is_executable(p))
}

/// Where a node's executable lives: a path relative to the graph file when `exec` contains
/// `/`, else a workspace binary next to the running binary, else a program on `PATH`.
pub fn resolve_exec(graph: &Graph, exec: &str) -> Result<PathBuf, String> {
    if exec.contains('/') {
        let p = graph.dir().join(exec);
        return if is_executable(&p) {
            Ok(p)
        } else {
            Err(format!(
                "executable {} not found or not executable",
                p.display()
            ))
        };
    }
    bin_dirs()
        .iter()
        .map(|d| d.join(exec))
        .find(|p| is_executable(p))
        .or_else(|| on_path(exec))
        .ok_or_else(|| {
            format!(
                "executable {exec:?} not found next to this binary or on PATH \
                 (build the workspace: cargo build --release --workspace)"
            )
        })
}

/// Directories holding workspace binaries: `$GRADEFLOW_BIN_DIR`, then the running binary's
/// directory (and its parent when running from `target/*/deps`, as tests do).
pub fn bin_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![];
    if let Some(d) = std::env::var_os("GRADEFLOW_BIN_DIR") {
        dirs.push(PathBuf::from(d));
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        dirs.push(dir.to_path_buf());
        if dir.ends_with("deps")
            && let Some(up) = dir.parent()
        {
            dirs.push(up.to_path_buf());
        }
    }
    dirs
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    p.metadata()
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

/// Ask an SDK node binary for its contract (`exe --contract`).
pub fn query_contract(program: &Program) -> Result<Contract, String> {
    let hint = match program.script {
        Some(_) => {
            "a Python node needs the gradeflow package in its interpreter: \
                    core/python/install.sh"
        }
        None => "set `contract = false` for non-SDK executables",
    };
    let out = run_with_timeout(program.command().arg("--contract"), CONTRACT_TIMEOUT)
        .map_err(|e| format!("{program} --contract {e} ({hint})"))?;
    if !out.status.success() {
        return Err(format!(
            "{program} --contract failed ({}): {} ({hint})",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    serde_json::from_slice(&out.stdout)
        .map_err(|e| format!("{program} --contract printed an invalid contract: {e}"))
}

/// Ask a validating node whether it accepts its entry `node` of the graph file `graph`
/// (`exe --validate --graph G --node ID`). `Err` means it could not be asked.
pub fn validate(program: &Program, graph: &Path, node: &str) -> Result<Validation, String> {
    let mut cmd = program.command();
    cmd.arg("--validate")
        .arg("--graph")
        .arg(graph)
        .arg("--node")
        .arg(node);
    let out = run_with_timeout(&mut cmd, VALIDATE_TIMEOUT)
        .map_err(|e| format!("{program} --validate {e}"))?;
    // A refusal exits non-zero and still prints its verdict.
    serde_json::from_slice(&out.stdout).map_err(|_| {
        format!(
            "{program} --validate failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )
    })
}

/// How long `--contract` may take: it only prints a constant.
const CONTRACT_TIMEOUT: Duration = Duration::from_secs(5);
/// How long `--validate` may take: it reads the node's model files.
const VALIDATE_TIMEOUT: Duration = Duration::from_secs(60);

/// Run a command to completion with its stdout and stderr captured, or kill it after
/// `timeout`. Both pipes are drained while it runs, so a chatty child cannot block.
fn run_with_timeout(cmd: &mut Command, timeout: Duration) -> Result<Output, String> {
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot be run: {e}"))?;
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(timeout) {
        Ok(out) => out.map_err(|e| e.to_string()),
        Err(_) => {
            // SAFETY: kill(2) only sends a signal. The pid is our child's: the waiting
            // thread reaps it only once it exits, which it has not done within the timeout.
            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
            let _ = rx.recv();
            Err(format!("did not answer within {} s", timeout.as_secs()))
        }
    }
}
