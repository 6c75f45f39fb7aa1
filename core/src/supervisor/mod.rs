//! The supervisor behind `gradeflow run`: starts every node as its own process, forwards
//! their logs, reads their statistics, restarts them per policy after cleaning the dead
//! process's iceoryx2 resources, and stops the graph gracefully.

pub mod process;
pub mod summary;

use crate::counters::Counters;
use crate::error::{Context, Error, ErrorKind, ExitClass, Result};
use crate::graph::{Graph, RestartPolicy, exec, split_port};
use crate::node::{self, stop_requested};
use crate::stats::NodeStats;
use crate::transport::{self, Ipc};
use iceoryx2::node::NodeView;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use process::{ExitStatus, Reaped};
use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
pub use summary::{EdgeSummary, NodeSummary, Summary};

#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Sources stop after emitting this many frames; the graph then drains and ends.
    pub max_frames: Option<u64>,
    /// Stop the graph after this long.
    pub duration: Option<Duration>,
    /// Print one status line per node this often (`None`: quiet).
    pub status_interval: Option<Duration>,
    /// How long nodes get to exit after SIGTERM before they are killed.
    pub grace: Duration,
    /// After all sources finished, how long the rest may take to drain.
    pub drain_timeout: Duration,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            max_frames: None,
            duration: None,
            status_interval: Some(Duration::from_secs(2)),
            grace: Duration::from_millis(1500),
            drain_timeout: Duration::from_secs(10),
        }
    }
}

/// Why the graph stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Every node finished by itself (end of stream).
    Completed,
    /// Stopped by SIGINT/SIGTERM or `--duration`.
    Stopped(String),
    /// A node failed and its restart policy did not allow (another) restart.
    Failed { node: String, reason: String },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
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

struct Proc {
    id: String,
    exe: PathBuf,
    policy: crate::graph::RestartSpec,
    is_source: bool,
    state: State,
    epoch: u32,
    restarts: u32,
    /// When the restarts within the current `restart_window_s` happened.
    recent_restarts: VecDeque<Instant>,
    consecutive_failures: u32,
    started: Instant,
    /// The node's frame accounting file, for the whole run ([`crate::counters`]).
    counters: PathBuf,
    /// (inputs, outputs) the counters are laid out for.
    ports: (usize, usize),
    /// Per input: frames the node had taken in but not settled when an incarnation died.
    lost_in_crash: Vec<u64>,
    /// The last error line the node logged, for the failure message.
    last_error: Arc<Mutex<Option<String>>>,
    /// Error lines already shown, so a node restarted into the same error says it once.
    shown_errors: Arc<Mutex<std::collections::HashSet<String>>>,
    stats_sub: Subscriber<Ipc, NodeStats, ()>,
    /// Latest statistics of the current incarnation.
    stats: NodeStats,
    /// Counters carried over from earlier incarnations.
    carried: summary::Carried,
    last_status: (Instant, u64),
    hz: f64,
}

/// Run `graph` until it completes, fails, is stopped by a signal or reaches a limit.
pub fn run(graph: &Graph, opts: &RunOptions) -> Result<(Outcome, Summary)> {
    stop_requested(); // install the signal handler first
    transport::quiet_iceoryx2();
    let namespace = graph.shm_namespace();
    ensure_not_running(&namespace)?;
    let cleaned = transport::cleanup_dead_nodes() + remove_stale_counters(&namespace);
    if cleaned > 0 {
        tracing::info!("removed stale shared memory of {cleaned} dead node(s)");
    }
    let graph_path = std::fs::canonicalize(&graph.path)?;
    let iox = transport::create_iox_node(&supervisor_node_name(&namespace))?;
    let mut procs = Vec::new();
    for n in start_order(graph).into_iter().filter(|n| !n.remote) {
        let id = (*n.id).clone();
        let exe = exec::resolve_exec(graph, &n.exec).map_err(Error::configuration)?;
        let ports = (n.inputs.len(), n.outputs.len());
        let counters = counters_path(&namespace, &id);
        Counters::create(&counters, ports.0, ports.1)?;
        let stats_sub = transport::open_stats_service(&iox, &namespace, &id)?
            .subscriber_builder()
            .create()
            .context(ErrorKind::Transport, "cannot subscribe to node statistics")?;
        procs.push(Proc {
            id,
            exe,
            policy: n.restart(),
            is_source: n.is_source(),
            state: State::Stopped,
            epoch: 0,
            restarts: 0,
            recent_restarts: VecDeque::new(),
            consecutive_failures: 0,
            started: Instant::now(),
            counters,
            ports,
            lost_in_crash: vec![0; ports.0],
            last_error: Arc::default(),
            shown_errors: Arc::default(),
            stats_sub,
            stats: NodeStats::default(),
            carried: summary::Carried::default(),
            last_status: (Instant::now(), 0),
            hz: 0.0,
        });
    }
    let started = Instant::now();
    let mut sup = Supervisor {
        graph,
        graph_path,
        opts,
        procs,
        iox,
        started,
    };
    for i in 0..sup.procs.len() {
        sup.spawn(i)?;
    }
    let outcome = sup.supervise();
    sup.shutdown();
    let summary = sup.summary(&outcome);
    for p in &sup.procs {
        let _ = std::fs::remove_file(&p.counters);
    }
    Ok((outcome, summary))
}

struct Supervisor<'a> {
    graph: &'a Graph,
    graph_path: PathBuf,
    opts: &'a RunOptions,
    procs: Vec<Proc>,
    iox: iceoryx2::node::Node<Ipc>,
    started: Instant,
}

const TICK: Duration = Duration::from_millis(20);
const DEAD_NODE_SCAN: Duration = Duration::from_millis(500);

impl Supervisor<'_> {
    fn spawn(&mut self, i: usize) -> Result<()> {
        let spec = self.graph.node(&self.procs[i].id).expect("node exists");
        let p = &mut self.procs[i];
        let mut cmd = Command::new(&p.exe);
        cmd.args(&spec.args)
            .env(node::env::GRAPH, &self.graph_path)
            .env(node::env::NODE, &p.id)
            .env(node::env::EPOCH, p.epoch.to_string())
            .env(node::env::COUNTERS, &p.counters)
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
            format!("cannot start node {:?} ({})", p.id, p.exe.display())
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
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines().map_while(|l| l.ok()) {
                    if let Some(message) = line.trim_start().strip_prefix("ERROR ") {
                        let message = message.trim().to_string();
                        *last_error.lock().expect("not poisoned") = Some(message.clone());
                        // An incarnation restarted into the error its predecessor gave.
                        if !shown.lock().expect("not poisoned").insert(message) {
                            continue;
                        }
                    }
                    eprintln!("{id:>12} | {line}");
                }
            });
        }
        // The child is reaped with wait4 (for its resource accounting), not through `child`.
        drop(child);
        p.state = State::Running { pid };
        p.started = Instant::now();
        tracing::debug!("started {} (pid {pid}, epoch {})", p.id, p.epoch);
        Ok(())
    }

    fn supervise(&mut self) -> Outcome {
        let deadline = self.opts.duration.map(|d| self.started + d);
        let mut last_scan = Instant::now();
        let mut last_print = Instant::now();
        let mut sources_done_at: Option<Instant> = None;
        loop {
            if self.iox.wait(TICK).is_err() || stop_requested() {
                return Outcome::Stopped("interrupted by signal".into());
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return Outcome::Stopped("duration reached".into());
            }
            self.read_stats();
            if let Some(failure) = self.reap_and_restart() {
                return failure;
            }
            if last_scan.elapsed() >= DEAD_NODE_SCAN {
                last_scan = Instant::now();
                // Also catches nodes that died outside our process tree (started by hand).
                let n = transport::cleanup_dead_nodes();
                if n > 0 {
                    tracing::warn!("cleaned up {n} dead iceoryx2 node(s)");
                }
            }
            if let Some(interval) = self.opts.status_interval
                && last_print.elapsed() >= interval
            {
                last_print = Instant::now();
                self.print_status();
            }
            let live = |s: State| matches!(s, State::Running { .. } | State::Restarting { .. });
            if !self.procs.iter().any(|p| live(p.state)) {
                return Outcome::Completed;
            }
            let sources_done = self
                .procs
                .iter()
                .filter(|p| p.is_source)
                .all(|p| !live(p.state));
            if sources_done {
                let at = *sources_done_at.get_or_insert_with(Instant::now);
                if at.elapsed() >= self.opts.drain_timeout {
                    tracing::warn!(
                        "sources finished {:?} ago but some nodes have not drained; stopping them",
                        self.opts.drain_timeout
                    );
                    return Outcome::Completed;
                }
            }
        }
    }

    fn read_stats(&mut self) {
        for p in &mut self.procs {
            while let Ok(Some(s)) = p.stats_sub.receive() {
                let s = *s.payload();
                if s.epoch != p.stats.epoch && p.stats.pid != 0 {
                    p.carried.absorb(&p.stats);
                }
                p.stats = s;
            }
        }
    }

    /// Reap exited children and apply their restart policies; `Some` for a fatal failure.
    fn reap_and_restart(&mut self) -> Option<Outcome> {
        let now = Instant::now();
        for i in 0..self.procs.len() {
            match self.procs[i].state {
                State::Running { pid } => {
                    let Some(reaped) = process::try_reap(pid) else {
                        continue;
                    };
                    self.read_stats();
                    if let Some(fatal) = self.exited(i, reaped) {
                        return Some(fatal);
                    }
                }
                State::Restarting { at } if now >= at => {
                    // The dead incarnation's ports must be gone before the new one opens them.
                    transport::cleanup_dead_nodes();
                    let p = &mut self.procs[i];
                    p.epoch += 1;
                    p.restarts += 1;
                    p.recent_restarts.push_back(now);
                    tracing::warn!(
                        "restarting {} (restart {} within {} s; at most {})",
                        p.id,
                        p.recent_restarts.len(),
                        p.policy.restart_window_s,
                        p.policy.max_restarts
                    );
                    if let Err(e) = self.spawn(i) {
                        return Some(Outcome::Failed {
                            node: self.procs[i].id.clone(),
                            reason: e.to_string(),
                        });
                    }
                }
                _ => {}
            }
        }
        None
    }

    fn exited(&mut self, i: usize, reaped: Reaped) -> Option<Outcome> {
        let draining = self.opts.max_frames.is_some();
        let p = &mut self.procs[i];
        p.carried.add_process(&reaped);
        p.settle_crash();
        let ok = reaped.status.success();
        let configuration = matches!(
            reaped.status,
            ExitStatus::Code(code) if ExitClass::of_code(code) == ExitClass::Configuration
        );
        let wants_restart = match p.policy.policy {
            _ if configuration => false,
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !ok,
            // A node that finished its stream is not restarted, even under `always`.
            RestartPolicy::Always => !(ok && (draining || p.stats.finished == 1)),
        };
        let error = p.last_error.lock().expect("not poisoned").take();
        let because = error.map(|e| format!(": {e}")).unwrap_or_default();
        if !wants_restart {
            if ok {
                tracing::info!("{} finished", p.id);
                p.state = State::Finished;
                return None;
            }
            p.state = State::Failed;
            let reason = if configuration {
                format!("configuration error, not restarted{because}")
            } else {
                format!(
                    "{} (restart policy {:?}){because}",
                    reaped.status, p.policy.policy
                )
            };
            return Some(Outcome::Failed {
                node: p.id.clone(),
                reason,
            });
        }
        let window = Duration::from_secs(p.policy.restart_window_s);
        while p
            .recent_restarts
            .front()
            .is_some_and(|t| t.elapsed() > window)
        {
            p.recent_restarts.pop_front();
        }
        if p.recent_restarts.len() as u32 >= p.policy.max_restarts {
            p.state = State::Failed;
            return Some(Outcome::Failed {
                node: p.id.clone(),
                reason: format!(
                    "{} after {} restarts within {} s (max_restarts reached){because}",
                    reaped.status,
                    p.recent_restarts.len(),
                    p.policy.restart_window_s
                ),
            });
        }
        // A node that ran for a while before failing starts its backoff afresh.
        if p.started.elapsed() > Duration::from_secs(30) {
            p.consecutive_failures = 0;
        }
        let backoff = p
            .policy
            .backoff_ms
            .saturating_mul(1u64 << p.consecutive_failures.min(16))
            .min(p.policy.max_backoff_ms);
        p.consecutive_failures += 1;
        tracing::warn!(
            "{} died ({}); restarting in {backoff} ms",
            p.id,
            reaped.status
        );
        p.state = State::Restarting {
            at: Instant::now() + Duration::from_millis(backoff),
        };
        None
    }

    /// SIGTERM every live node, SIGKILL what is left after the grace period.
    fn shutdown(&mut self) {
        for p in &mut self.procs {
            match p.state {
                State::Running { pid } => process::signal(pid, libc::SIGTERM),
                State::Restarting { .. } => p.state = State::Stopped,
                _ => {}
            }
        }
        let deadline = Instant::now() + self.opts.grace;
        loop {
            let mut running = false;
            for p in &mut self.procs {
                if let State::Running { pid } = p.state {
                    if let Some(r) = process::try_reap(pid) {
                        p.carried.add_process(&r);
                        p.state = if r.status == ExitStatus::Code(0) {
                            State::Finished
                        } else {
                            State::Stopped
                        };
                    } else {
                        running = true;
                    }
                }
            }
            if !running {
                break;
            }
            if Instant::now() >= deadline {
                for p in &mut self.procs {
                    if let State::Running { pid } = p.state {
                        tracing::warn!(
                            "{} did not stop within {:?}; killing it",
                            p.id,
                            self.opts.grace
                        );
                        process::signal(pid, libc::SIGKILL);
                        if let Some(r) = process::reap_blocking(pid) {
                            p.carried.add_process(&r);
                        }
                        p.state = State::Stopped;
                    }
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.read_stats();
        transport::cleanup_dead_nodes();
    }

    fn print_status(&mut self) {
        let elapsed = self.started.elapsed().as_secs_f64();
        let mut out = format!("── {} t={elapsed:.1}s", self.graph.name());
        for p in &mut self.procs {
            let frames = p.carried.frames + p.stats.frames();
            let (t0, f0) = p.last_status;
            let dt = t0.elapsed().as_secs_f64();
            if dt > 0.0 {
                p.hz = frames.saturating_sub(f0) as f64 / dt;
            }
            p.last_status = (Instant::now(), frames);
            let cpu_ms = p.carried.cpu.as_secs_f64() * 1e3
                + match p.state {
                    State::Running { pid } => {
                        process::live_cpu(pid).map_or(0.0, |c| c.as_secs_f64() * 1e3)
                    }
                    _ => 0.0,
                };
            let per_frame = if frames > 0 {
                cpu_ms / frames as f64
            } else {
                0.0
            };
            let state = match p.state {
                State::Running { .. } => "running",
                State::Restarting { .. } => "restarting",
                State::Finished => "finished",
                State::Failed => "FAILED",
                State::Stopped => "stopped",
            };
            out.push_str(&format!(
                "\n  {:<14} {:>8.1} Hz  lat p50 {:>7.2} p99 {:>7.2} ms  drop {:>6}  restarts {}  cpu {:>6.2} ms/frame  {state}",
                p.id,
                p.hz,
                p.stats.latency_p50_ns as f64 / 1e6,
                p.stats.latency_p99_ns as f64 / 1e6,
                p.carried.dropped() + p.stats.dropped(),
                p.restarts,
                per_frame,
            ));
        }
        eprintln!("{out}");
    }

    fn summary(&self, outcome: &Outcome) -> Summary {
        let mut s = Summary::new(self.graph.name(), outcome, self.started.elapsed());
        for p in &self.procs {
            s.nodes.insert(
                p.id.clone(),
                NodeSummary::new(&p.carried, &p.stats, p.restarts),
            );
        }
        s.edges = self.edges();
        s
    }

    /// The accounting of every edge whose two ends this supervisor ran.
    fn edges(&self) -> Vec<EdgeSummary> {
        // Each node's counters, read once (a producer feeds several edges).
        let snapshots: std::collections::HashMap<&str, crate::counters::Snapshot> = self
            .procs
            .iter()
            .filter_map(|p| {
                let s = Counters::read(&p.counters, p.ports.0, p.ports.1).ok()?;
                Some((p.id.as_str(), s))
            })
            .collect();
        let mut edges = vec![];
        for consumer in &self.procs {
            let spec = self.graph.node(&consumer.id).expect("node exists");
            let Some(theirs) = snapshots.get(consumer.id.as_str()) else {
                continue;
            };
            for (input, (name, table)) in spec.inputs.iter().enumerate() {
                let Some((src, out)) = table.0.from.as_ref().and_then(|f| split_port(f)) else {
                    continue;
                };
                let out_index = self
                    .graph
                    .node(src)
                    .and_then(|n| n.outputs.keys().position(|k| k == out));
                let (Some(out_index), Some(ours)) = (out_index, snapshots.get(src)) else {
                    continue;
                };
                edges.push(EdgeSummary::new(
                    format!("{src}/{out}"),
                    format!("{}.{name}", consumer.id),
                    ours,
                    out_index,
                    theirs,
                    input,
                    consumer.lost_in_crash[input],
                ));
            }
        }
        edges
    }
}

impl Proc {
    /// What the dead incarnation held and never settled is lost with it: count it, so the
    /// next incarnation's counts balance on their own.
    fn settle_crash(&mut self) {
        let Ok(snapshot) = Counters::read(&self.counters, self.ports.0, self.ports.1) else {
            return;
        };
        for (port, lost) in self.lost_in_crash.iter_mut().enumerate() {
            *lost = snapshot.held(port);
        }
    }
}

/// Where the nodes' counters live: shared memory where the system has it.
fn counters_dir() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        shm.to_path_buf()
    } else {
        std::env::temp_dir()
    }
}

/// The counters file of `node` in a run of the graph whose shared memory is `namespace`.
pub fn counters_path(namespace: &str, node: &str) -> PathBuf {
    counters_dir().join(format!("gradeflow.{namespace}.{node}.counters"))
}

/// Counters files a supervisor of this graph left when it was killed; none can be in use,
/// since a second supervisor of a running graph is refused.
fn remove_stale_counters(namespace: &str) -> usize {
    let prefix = format!("gradeflow.{namespace}.");
    let Ok(entries) = std::fs::read_dir(counters_dir()) else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(&prefix) && name.ends_with(".counters")
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

fn supervisor_node_name(graph: &str) -> String {
    format!("gradeflow/{graph}/@supervisor")
}

/// Refuse to start a second instance of a graph on this host: their services would mix.
fn ensure_not_running(graph: &str) -> Result<()> {
    let name = supervisor_node_name(graph);
    let mut running = false;
    let _ = iceoryx2::node::Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Alive(view) = &state
            && view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
        {
            running = true;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    if running {
        return Err(Error::configuration(format!(
            "graph {graph:?} is already running on this host (stop its supervisor first)"
        )));
    }
    Ok(())
}

/// Consumers before producers, so lossless edges are connected before frames flow.
fn start_order(graph: &Graph) -> Vec<&crate::graph::NodeSpec> {
    let mut depth: std::collections::HashMap<&str, usize> =
        graph.nodes().map(|n| (n.id.as_str(), 0)).collect();
    // The graph is acyclic (checked at load), so this settles within |nodes| rounds.
    for _ in 0..graph.spec.node.len() {
        for n in graph.nodes() {
            for input in n.inputs.values() {
                if let Some((src, _)) = input.0.from.as_ref().and_then(|f| split_port(f)) {
                    let d = depth[src] + 1;
                    let e = depth.get_mut(n.id.as_str()).expect("known node");
                    *e = (*e).max(d);
                }
            }
        }
    }
    let mut nodes: Vec<_> = graph.nodes().collect();
    nodes.sort_by_key(|n| std::cmp::Reverse(depth[n.id.as_str()]));
    nodes
}
