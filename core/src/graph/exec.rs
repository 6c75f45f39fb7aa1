//! Node executables: where they are, and what they answer when asked about a graph
//! without running it (`--contract`, `--validate`).

use super::Graph;
use crate::contract::{Contract, Validation};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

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
    let mut dirs = bin_dirs();
    if let Some(path) = std::env::var_os("PATH") {
        dirs.extend(std::env::split_paths(&path));
    }
    dirs.iter()
        .map(|d| d.join(exec))
        .find(|p| is_executable(p))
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
pub fn query_contract(exe: &Path) -> Result<Contract, String> {
    let out =
        run_with_timeout(Command::new(exe).arg("--contract"), CONTRACT_TIMEOUT).map_err(|e| {
            format!(
                "{} --contract {e} (set `contract = false` for non-SDK executables)",
                exe.display()
            )
        })?;
    if !out.status.success() {
        return Err(format!(
            "{} --contract failed ({}): {} (set `contract = false` for non-SDK executables)",
            exe.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| {
        format!(
            "{} --contract printed an invalid contract: {e}",
            exe.display()
        )
    })
}

/// Ask a validating node whether it accepts its entry `node` of the graph file `graph`
/// (`exe --validate --graph G --node ID`). `Err` means it could not be asked.
pub fn validate(exe: &Path, graph: &Path, node: &str) -> Result<Validation, String> {
    let mut cmd = Command::new(exe);
    cmd.arg("--validate")
        .arg("--graph")
        .arg(graph)
        .arg("--node")
        .arg(node);
    let out = run_with_timeout(&mut cmd, VALIDATE_TIMEOUT)
        .map_err(|e| format!("{} --validate {e}", exe.display()))?;
    // A refusal exits non-zero and still prints its verdict.
    serde_json::from_slice(&out.stdout).map_err(|_| {
        format!(
            "{} --validate failed ({}): {}",
            exe.display(),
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
