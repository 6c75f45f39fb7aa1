//! The supervisor behind `gradeflow run`: starts every node as its own process, forwards
//! their logs, reads their statistics, restarts them per policy after cleaning the dead
//! process's iceoryx2 resources, and stops the graph gracefully.

mod child;
mod footprint;
pub mod process;
mod restart;
mod status;
pub mod summary;

use crate::counters::Counters;
use crate::error::{Context, Error, ErrorKind, Result};
use crate::graph::{Graph, exec, split_port};
use crate::node::stop_requested;
use crate::stats::NodeStats;
use crate::transport::{self, Ipc};
use child::{Proc, State};
pub use footprint::counters_path;
use footprint::{ensure_not_running, remove_stale_counters, supervisor_node_name};
use process::{ExitStatus, Reaped};
use restart::{Exit, History, Verdict};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
pub use summary::{EdgeSummary, NodeSummary, Summary};

/// How `gradeflow run` runs a graph: its limits and how it reports and stops.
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
    Failed {
        /// The id of the node that failed.
        node: String,
        /// Why: how it exited and the error it last reported, or why it could not be started.
        reason: String,
    },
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
        let program = exec::resolve_program(graph, n).map_err(Error::configuration)?;
        let ports = (n.inputs.len(), n.outputs.len());
        let counters = counters_path(&namespace, &id);
        Counters::create(&counters, ports.0, ports.1)?;
        let stats_sub = transport::open_stats_service(&iox, &namespace, &id)?
            .subscriber_builder()
            .create()
            .context(ErrorKind::Transport, "cannot subscribe to node statistics")?;
        procs.push(Proc {
            id,
            program,
            policy: n.restart(),
            is_source: n.is_source(),
            state: State::Stopped,
            epoch: 0,
            restarts: 0,
            history: History::default(),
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
        clock_origin_ns: crate::tensor::now_ns(),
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
    /// The wall clock at the start, which the sources' frame slots count from, restarts
    /// included ([`crate::node::env::CLOCK_ORIGIN`]).
    clock_origin_ns: u64,
}

const TICK: Duration = Duration::from_millis(20);
const DEAD_NODE_SCAN: Duration = Duration::from_millis(500);

impl Supervisor<'_> {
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
                    p.history.restarted(now);
                    tracing::warn!(
                        "restarting {} (restart {} within {} s; at most {})",
                        p.id,
                        p.history.recent(),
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
        let exit = Exit {
            status: reaped.status,
            finished_stream: p.stats.finished == 1,
            draining,
            ran_for: p.started.elapsed(),
            last_error: p.last_error.lock().expect("not poisoned").take(),
        };
        match p.history.decide(&p.policy, &exit, Instant::now()) {
            Verdict::Finished => {
                tracing::info!("{} finished", p.id);
                p.state = State::Finished;
                None
            }
            Verdict::Fail(reason) => {
                p.state = State::Failed;
                Some(Outcome::Failed {
                    node: p.id.clone(),
                    reason,
                })
            }
            Verdict::RestartIn(backoff) => {
                tracing::warn!(
                    "{} died ({}); restarting in {} ms",
                    p.id,
                    reaped.status,
                    backoff.as_millis()
                );
                p.state = State::Restarting {
                    at: Instant::now() + backoff,
                };
                None
            }
        }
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
