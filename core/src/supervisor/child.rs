//! A node's process as the supervisor keeps it: its state, restart history and counters,
//! how it is started, and how its log lines reach the supervisor's terminal.

use super::restart::History;
use super::{Supervisor, process, summary};
use crate::counters::Counters;
use crate::error::{Context, ErrorKind, Result};
use crate::graph::exec::Program;
use crate::node;
use crate::stats::NodeStats;
use crate::transport::Ipc;
use iceoryx2::port::subscriber::Subscriber;
use std::collections::HashSet;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum State {
    Running {
        pid: u32,
    },
    /// Waiting for its restart backoff to pass.
    Restarting {
        at: Instant,
    },
    Finished,
    Failed,
    Stopped,
}

pub(super) struct Proc {
    pub(super) id: String,
    pub(super) program: Program,
    pub(super) policy: crate::graph::RestartSpec,
    pub(super) is_source: bool,
    pub(super) state: State,
    pub(super) epoch: u32,
    pub(super) restarts: u32,
    pub(super) history: History,
    pub(super) started: Instant,
    /// The node's frame accounting file, for the whole run ([`crate::counters`]).
    pub(super) counters: PathBuf,
    /// (inputs, outputs) the counters are laid out for.
    pub(super) ports: (usize, usize),
    /// Per input: frames the node had taken in but not settled when an incarnation died.
    pub(super) lost_in_crash: Vec<u64>,
    /// The last error line the node logged, for the failure message.
    pub(super) last_error: Arc<Mutex<Option<String>>>,
    /// Error lines already shown, so a node restarted into the same error says it once.
    pub(super) shown_errors: Arc<Mutex<HashSet<String>>>,
    pub(super) stats_sub: Subscriber<Ipc, NodeStats, ()>,
    /// Latest statistics of the current incarnation.
    pub(super) stats: NodeStats,
    /// Counters carried over from earlier incarnations.
    pub(super) carried: summary::Carried,
    pub(super) last_status: (Instant, u64),
    pub(super) hz: f64,
}

impl Supervisor<'_> {
    /// Start (or restart) node `i` with the environment the SDK reads.
    pub(super) fn spawn(&mut self, i: usize) -> Result<()> {
        let spec = self.graph.node(&self.procs[i].id).expect("node exists");
        let p = &mut self.procs[i];
        let mut cmd = p.program.command();
        cmd.args(&spec.args)
            .env(node::env::GRAPH, &self.graph_path)
            .env(node::env::NODE, &p.id)
            .env(node::env::EPOCH, p.epoch.to_string())
            .env(node::env::COUNTERS, &p.counters)
            .env(node::env::CLOCK_ORIGIN, self.clock_origin_ns.to_string())
            .env(node::env::SUPERVISED, "1");
        if let Some(h) = self.graph.host() {
            cmd.env(node::env::HOST, h);
        }
        if let Some(profile) = &self.graph.profile {
            cmd.env(node::env::PROFILE, profile);
        }
        for (k, v) in &spec.env {
            cmd.env(k, &**v);
        }
        if p.is_source
            && let Some(n) = self.opts.max_frames
        {
            cmd.env(node::env::MAX_FRAMES, n.to_string());
        }
        let mut child = process::spawn(cmd).with_context(ErrorKind::Io, || {
            format!("cannot start node {:?} ({})", p.id, p.program)
        })?;
        let pid = child.id();
        for stream in [
            child
                .stdout
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            child
                .stderr
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        ]
        .into_iter()
        .flatten()
        {
            let id = p.id.clone();
            let (last_error, shown) = (p.last_error.clone(), p.shown_errors.clone());
            std::thread::spawn(move || forward_log(&id, stream, &last_error, &shown));
        }
        // The child is reaped with wait4 (for its resource accounting), not through `child`.
        drop(child);
        p.state = State::Running { pid };
        p.started = Instant::now();
        tracing::debug!("started {} (pid {pid}, epoch {})", p.id, p.epoch);
        Ok(())
    }
}

/// Forward a node's log lines to this terminal under its id, keeping its last error for
/// the failure message. An error, with the lines that continue it (a Python traceback), is
/// shown once: an incarnation restarted into the error its predecessor gave does not
/// repeat it.
fn forward_log(
    id: &str,
    stream: Box<dyn std::io::Read + Send>,
    last_error: &Mutex<Option<String>>,
    shown: &Mutex<HashSet<String>>,
) {
    let mut repeated = false;
    for line in BufReader::new(stream).lines().map_while(|l| l.ok()) {
        let record = line.trim_start();
        if let Some(message) = record.strip_prefix("ERROR ") {
            let message = message.trim().to_string();
            *last_error.lock().expect("not poisoned") = Some(message.clone());
            repeated = !shown.lock().expect("not poisoned").insert(message);
        } else if LEVELS.iter().any(|l| record.starts_with(l)) {
            repeated = false;
        }
        if !repeated {
            eprintln!("{id:>12} | {line}");
        }
    }
}

/// How the node SDK's log records start (any other line continues the record before it).
const LEVELS: [&str; 4] = ["WARN ", "INFO ", "DEBUG ", "TRACE "];

impl Proc {
    /// What the dead incarnation held and never settled is lost with it: count it, so the
    /// next incarnation's counts balance on their own.
    pub(super) fn settle_crash(&mut self) {
        let Ok(snapshot) = Counters::read(&self.counters, self.ports.0, self.ports.1) else {
            return;
        };
        for (port, lost) in self.lost_in_crash.iter_mut().enumerate() {
            *lost = snapshot.held(port);
        }
    }
}
