//! Child processes: spawning in their own process group, reaping with the kernel's resource
//! accounting (`wait4`), and reading live CPU time from `/proc`.

use std::io;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitStatus {
    /// Exited by itself with this status (78: a configuration error, never restarted).
    Code(i32),
    /// Killed by this signal (`libc::SIGKILL`, …).
    Signal(i32),
}

impl ExitStatus {
    /// Exited with status 0.
    pub fn success(self) -> bool {
        self == ExitStatus::Code(0)
    }
}

impl std::fmt::Display for ExitStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExitStatus::Code(c) => write!(f, "exit status {c}"),
            ExitStatus::Signal(s) => write!(f, "killed by signal {s} ({})", signal_name(*s)),
        }
    }
}

fn signal_name(s: i32) -> &'static str {
    match s {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        _ => "?",
    }
}

/// What the kernel accounted for a reaped child.
#[derive(Debug, Clone, Copy)]
pub struct Reaped {
    /// How it ended.
    pub status: ExitStatus,
    /// User plus system CPU time of the process.
    pub cpu: Duration,
    /// Peak resident set size, KiB (`ru_maxrss`).
    pub max_rss_kb: u64,
    /// Page faults served without I/O (`ru_minflt`): mostly fresh pages of memory the
    /// process had handed back ([`crate::heap`]).
    pub minor_faults: u64,
}

/// Spawn `cmd` in its own process group (so a terminal's Ctrl-C reaches only the
/// supervisor, which then stops the nodes in order) and make it die with the supervisor.
pub fn spawn(mut cmd: Command) -> io::Result<Child> {
    use std::os::unix::process::CommandExt;
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0);
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.spawn()
}

/// Reap `pid` if it has exited, without blocking.
pub fn try_reap(pid: u32) -> Option<Reaped> {
    reap(pid, libc::WNOHANG)
}

/// Wait for `pid` to exit.
pub fn reap_blocking(pid: u32) -> Option<Reaped> {
    reap(pid, 0)
}

fn reap(pid: u32, options: i32) -> Option<Reaped> {
    let mut status = 0;
    // SAFETY: plain syscall with valid out-pointers.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid as libc::pid_t, &mut status, options, &mut usage) };
    if r != pid as libc::pid_t {
        return None;
    }
    let status = if libc::WIFEXITED(status) {
        ExitStatus::Code(libc::WEXITSTATUS(status))
    } else {
        ExitStatus::Signal(libc::WTERMSIG(status))
    };
    let tv = |t: libc::timeval| Duration::new(t.tv_sec as u64, t.tv_usec as u32 * 1000);
    Some(Reaped {
        status,
        cpu: tv(usage.ru_utime) + tv(usage.ru_stime),
        max_rss_kb: usage.ru_maxrss as u64,
        minor_faults: usage.ru_minflt as u64,
    })
}

/// Send signal `sig` to process `pid` (not its group); errors (the process is gone) are ignored.
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: plain syscall; a stale pid is harmless because we have not reaped it yet.
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

/// CPU time (user + system) of a live process, from `/proc/<pid>/stat`.
pub fn live_cpu(pid: u32) -> Option<Duration> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may contain spaces; fields after its closing parenthesis are fixed.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    Some(Duration::from_nanos(ticks * 1_000_000_000 / hz))
}
