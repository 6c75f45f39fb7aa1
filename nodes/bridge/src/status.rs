//! Node health as remote users see it: each local node's latest statistics record (the
//! same iceoryx2 service the supervisor reads), with its rate over the last interval.

use gradeflow_core::error::{Context, ErrorKind};
use gradeflow_core::graph::Graph;
use gradeflow_core::stats::NodeStats;
use gradeflow_core::transport::{self, Ipc};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// One node's health, from its latest statistics record.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct NodeHealth {
    /// The process is running and has not finished.
    pub alive: bool,
    /// The node has finished (its inputs ended, or its frame limit was reached).
    pub finished: bool,
    /// The process id.
    pub pid: u32,
    /// Restarts so far (the current process's epoch).
    pub restarts: u32,
    /// Frames the node has processed.
    pub frames: u64,
    /// Its frame rate over the last interval.
    pub hz: f64,
    /// Median latency (ms).
    pub latency_p50_ms: f64,
    /// 99th-percentile latency (ms).
    pub latency_p99_ms: f64,
    /// Frames it dropped, for any reason.
    pub dropped: u64,
}

/// A host's report on its nodes, what `@status` answers.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Status {
    /// The graph's name.
    pub graph: String,
    /// The host this report comes from (multi-host graphs).
    pub host: Option<String>,
    /// When the report was made (ns since the UNIX epoch).
    pub time_ns: u64,
    /// Each local node's health, by id.
    pub nodes: BTreeMap<String, NodeHealth>,
}

type StatsSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, NodeStats, ()>;

struct Watched {
    id: String,
    sub: StatsSubscriber,
    last: Option<NodeStats>,
    /// (when, frames) at the previous rate sample.
    mark: (Instant, u64),
    hz: f64,
}

/// Reads the statistics of every node of this host. Not `Send` (iceoryx2 ports): create
/// and use it on one thread.
pub struct StatusBoard {
    graph: String,
    host: Option<String>,
    _iox: iceoryx2::node::Node<Ipc>,
    nodes: Vec<Watched>,
}

fn process_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    pid != 0 && unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
}

impl StatusBoard {
    /// `reader` names this board's iceoryx2 node (unique per process).
    pub fn new(graph: &Graph, reader: &str) -> gradeflow_core::Result<StatusBoard> {
        let ns = graph.shm_namespace();
        let iox = transport::create_iox_node(&transport::iox_node_name(&ns, reader))?;
        let mut nodes = vec![];
        for n in graph.nodes().filter(|n| !n.remote) {
            let id = (*n.id).clone();
            let sub = transport::open_stats_service(&iox, &ns, &id)?
                .subscriber_builder()
                .create()
                .context(ErrorKind::Transport, "cannot subscribe to statistics")?;
            nodes.push(Watched {
                id,
                sub,
                last: None,
                mark: (Instant::now(), 0),
                hz: 0.0,
            });
        }
        Ok(StatusBoard {
            graph: graph.name().to_string(),
            host: graph.host().map(str::to_string),
            _iox: iox,
            nodes,
        })
    }

    /// Read what arrived and report. Rates are averaged over at least `window`.
    pub fn poll(&mut self, window: Duration) -> Status {
        let mut status = Status {
            graph: self.graph.clone(),
            host: self.host.clone(),
            time_ns: gradeflow_core::tensor::now_ns(),
            nodes: BTreeMap::new(),
        };
        for w in &mut self.nodes {
            while let Ok(Some(s)) = w.sub.receive() {
                if w.last.is_some_and(|l| l.pid != s.pid) {
                    w.mark = (Instant::now(), 0);
                }
                w.last = Some(*s.payload());
            }
            let Some(s) = w.last else {
                status.nodes.insert(w.id.clone(), NodeHealth::default());
                continue;
            };
            let frames = s.frames();
            let dt = w.mark.0.elapsed();
            if dt >= window {
                w.hz = frames.saturating_sub(w.mark.1) as f64 / dt.as_secs_f64();
                w.mark = (Instant::now(), frames);
            }
            status.nodes.insert(
                w.id.clone(),
                NodeHealth {
                    alive: s.finished == 0 && process_alive(s.pid),
                    finished: s.finished != 0,
                    pid: s.pid,
                    restarts: s.epoch,
                    frames,
                    hz: w.hz,
                    latency_p50_ms: s.latency_p50_ns as f64 / 1e6,
                    latency_p99_ms: s.latency_p99_ns as f64 / 1e6,
                    dropped: s.dropped(),
                },
            );
        }
        status
    }
}
