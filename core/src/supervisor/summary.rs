//! The run summary (`gradeflow run --summary FILE`): per node, what it did and what it cost.

use super::process::Reaped;
use super::{Outcome, Supervisor};
use crate::counters::{Counters, InputCount, OutputCount, Snapshot};
use crate::graph::split_port;
use crate::stats::NodeStats;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Duration;

/// Totals of a node's finished incarnations (restarts start their counters from zero).
#[derive(Debug, Default, Clone)]
pub(crate) struct Carried {
    /// Frames handled ([`NodeStats::frames`]) by the finished incarnations.
    pub frames: u64,
    /// Drop counters, from here to `dropped_expired`: summed like [`NodeStats`]' fields of
    /// the same names.
    pub dropped_overflow: u64,
    pub dropped_stale: u64,
    pub dropped_unmatched: u64,
    pub dropped_backpressure: u64,
    pub dropped_malformed: u64,
    pub dropped_remote: u64,
    pub dropped_expired: u64,
    /// CPU time of reaped processes, as the kernel accounted it.
    pub cpu: Duration,
    /// Largest peak RSS of the reaped processes, KiB (the kernel's `ru_maxrss`).
    pub peak_rss_kb: u64,
    /// Minor page faults of the reaped processes.
    pub minor_faults: u64,
    /// Earliest first frame of the incarnations, ns since the UNIX epoch (0: none yet).
    pub first_frame_ns: u64,
    /// Latest last frame of the incarnations, ns since the UNIX epoch.
    pub last_frame_ns: u64,
}

impl Carried {
    /// Fold the final statistics of an incarnation that has been replaced.
    pub fn absorb(&mut self, s: &NodeStats) {
        self.frames += s.frames();
        self.dropped_overflow += s.dropped_overflow;
        self.dropped_stale += s.dropped_stale;
        self.dropped_unmatched += s.dropped_unmatched;
        self.dropped_backpressure += s.dropped_backpressure;
        self.dropped_malformed += s.dropped_malformed;
        self.dropped_remote += s.dropped_remote;
        self.dropped_expired += s.dropped_expired;
        self.span(s);
    }

    fn span(&mut self, s: &NodeStats) {
        if s.first_frame_ns > 0
            && (self.first_frame_ns == 0 || s.first_frame_ns < self.first_frame_ns)
        {
            self.first_frame_ns = s.first_frame_ns;
        }
        self.last_frame_ns = self.last_frame_ns.max(s.last_frame_ns);
    }

    /// Every frame the finished incarnations dropped, the sum of the `dropped_*` fields.
    pub fn dropped(&self) -> u64 {
        self.dropped_overflow
            + self.dropped_stale
            + self.dropped_unmatched
            + self.dropped_backpressure
            + self.dropped_malformed
            + self.dropped_remote
            + self.dropped_expired
    }

    /// Add a reaped process's CPU time, peak RSS and page faults.
    pub fn add_process(&mut self, r: &Reaped) {
        self.cpu += r.cpu;
        self.minor_faults += r.minor_faults;
        self.peak_rss_kb = self.peak_rss_kb.max(r.max_rss_kb);
    }
}

/// One node's line of the run summary, over all its incarnations unless a field says otherwise.
#[derive(Debug, Clone, Serialize)]
pub struct NodeSummary {
    /// Frames the node handled: published, or received for a sink.
    pub frames: u64,
    /// The node's rate, Hz: frames after the first over the time from its first frame to its last.
    pub hz: f64,
    /// Acquisition-to-publish latency of the node's outputs (sinks: to receipt), last incarnation.
    pub latency_p50_ms: f64,
    /// 99th percentile of the same latency, ms, last incarnation.
    pub latency_p99_ms: f64,
    /// CPU time (user + system) per frame handled, ms.
    pub cpu_ms_per_frame: f64,
    /// Largest peak RSS of the node's processes, MiB.
    pub peak_rss_mb: f64,
    /// Minor page faults of the node's processes (a frame loop that faults every frame is
    /// handing memory back to the kernel and taking it again).
    pub minor_faults: u64,
    /// All frames lost or discarded, the sum of the `dropped_*` counts below.
    pub dropped: u64,
    /// Times the supervisor restarted the node.
    pub restarts: u32,
    /// Lost in a latest-only ring before the node received them.
    pub dropped_overflow: u64,
    /// Skipped because a newer frame was queued (latest-only inputs).
    pub dropped_stale: u64,
    /// Discarded because partner inputs never delivered the same frame id.
    pub dropped_unmatched: u64,
    /// Not delivered to a lossless consumer because the producer was stopping.
    pub dropped_backpressure: u64,
    /// Received tensors rejected as malformed.
    pub dropped_malformed: u64,
    /// Lost between hosts (sequence gaps on a Zenoh link) or not taken by a remote host.
    pub dropped_remote: u64,
    /// Older than an input's age bound (`max_age_ms`) before it could be delivered.
    pub dropped_expired: u64,
    /// Total CPU time of the node's processes.
    pub cpu_ms: f64,
}

impl NodeSummary {
    /// The summary of a node from its finished incarnations and its last one's statistics.
    pub(crate) fn new(carried: &Carried, last: &NodeStats, restarts: u32) -> NodeSummary {
        let mut span = carried.clone();
        span.span(last);
        let frames = carried.frames + last.frames();
        let secs = span.last_frame_ns.saturating_sub(span.first_frame_ns) as f64 / 1e9;
        let hz = if frames > 1 && secs > 0.0 {
            (frames - 1) as f64 / secs
        } else {
            0.0
        };
        let cpu_ms = carried.cpu.as_secs_f64() * 1e3;
        NodeSummary {
            frames,
            hz,
            latency_p50_ms: last.latency_p50_ns as f64 / 1e6,
            latency_p99_ms: last.latency_p99_ns as f64 / 1e6,
            cpu_ms_per_frame: if frames > 0 {
                cpu_ms / frames as f64
            } else {
                0.0
            },
            peak_rss_mb: carried.peak_rss_kb as f64 / 1024.0,
            minor_faults: carried.minor_faults,
            dropped: carried.dropped() + last.dropped(),
            restarts,
            dropped_overflow: carried.dropped_overflow + last.dropped_overflow,
            dropped_stale: carried.dropped_stale + last.dropped_stale,
            dropped_unmatched: carried.dropped_unmatched + last.dropped_unmatched,
            dropped_backpressure: carried.dropped_backpressure + last.dropped_backpressure,
            dropped_malformed: carried.dropped_malformed + last.dropped_malformed,
            dropped_remote: carried.dropped_remote + last.dropped_remote,
            dropped_expired: carried.dropped_expired + last.dropped_expired,
            cpu_ms,
        }
    }
}

/// One edge of the graph over the whole run, from the producer's and the consumer's
/// counters ([`crate::counters`]). Every frame the producer published is in exactly one
/// of: `overflow`, `missed`, or `received`; every frame received is in exactly one of
/// `delivered`, `stale`, `unmatched`, `expired`, `malformed`, `lost_in_crash`, `held`.
///
/// `latency_p50_ms` / `latency_p99_ms`: how long the delivered frames took from their
/// publication to their delivery to the consumer's body (transport, queueing behind the
/// consumer, waiting for the partners of an aligned set), to within 13 %: the per-hop
/// breakdown of a pipeline's latency, beside each node's own acquisition-to-publication
/// latency.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct EdgeSummary {
    /// `node/output`.
    pub from: String,
    /// `node.input`.
    pub to: String,
    /// Frames the producer published on the output, over all its incarnations.
    pub published: u64,
    /// Frames the consumer took from its subscriber (end-of-stream not included).
    pub received: u64,
    /// Frames delivered to the consumer's body in input sets.
    pub delivered: u64,
    /// Lost in a latest-only ring (sequence gaps).
    pub overflow: u64,
    /// Superseded by a newer frame, or not newer than a frame already taken.
    pub stale: u64,
    /// Partner frames never arrived.
    pub unmatched: u64,
    /// Past the input's age bound (`max_age_ms`).
    pub expired: u64,
    /// Rejected as malformed (header, dtype or shape).
    pub malformed: u64,
    /// Taken in by a consumer incarnation that died before it settled them.
    pub lost_in_crash: u64,
    /// Published but never taken in: sent while the consumer was down, lost with a dead
    /// producer's shared memory, or given up at shutdown (the rest of `published`).
    pub missed: u64,
    /// Still queued in the consumer when the run ended.
    pub held: u64,
    /// Median publication-to-delivery latency (ms); `None` before a delivery.
    pub latency_p50_ms: Option<f64>,
    /// 99th percentile publication-to-delivery latency (ms).
    pub latency_p99_ms: Option<f64>,
}

impl EdgeSummary {
    /// `producer`'s output `out` to `consumer`'s input `input`; `lost_in_crash` as the
    /// supervisor settled it at the consumer's deaths.
    pub fn new(
        from: String,
        to: String,
        producer: &Snapshot,
        out: usize,
        consumer: &Snapshot,
        input: usize,
        lost_in_crash: u64,
    ) -> EdgeSummary {
        let get = |c: InputCount| consumer.input(input, c);
        let published = producer.output(out, OutputCount::Published);
        let received = get(InputCount::Received);
        let overflow = get(InputCount::Overflow);
        EdgeSummary {
            from,
            to,
            published,
            received,
            delivered: get(InputCount::Delivered),
            overflow,
            stale: get(InputCount::Stale),
            unmatched: get(InputCount::Unmatched),
            expired: get(InputCount::Expired),
            malformed: get(InputCount::Malformed),
            lost_in_crash,
            missed: published.saturating_sub(received + overflow),
            held: consumer.held(input).saturating_sub(lost_in_crash),
            latency_p50_ms: consumer.latency_quantile_ms(input, 0.5),
            latency_p99_ms: consumer.latency_quantile_ms(input, 0.99),
        }
    }

    /// The counts add up: nothing received is unaccounted for, and the consumer never
    /// received more than was published.
    pub fn balances(&self) -> bool {
        self.received + self.overflow + self.missed == self.published
            && self.delivered
                + self.stale
                + self.unmatched
                + self.expired
                + self.malformed
                + self.lost_in_crash
                + self.held
                == self.received
    }
}

/// What `gradeflow run --summary FILE` writes: the run's end, every node and every edge.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The graph's name.
    pub graph: String,
    /// How the run ended: `completed`, `stopped: WHY` or `failed: node "ID": REASON`.
    pub outcome: String,
    /// Wall-clock length of the run, seconds.
    pub duration_s: f64,
    /// Frames the sources produced (the most of any node without inputs).
    pub source_frames: u64,
    /// CPU time of every node's processes together, ms.
    pub cpu_ms: f64,
    /// The graph's CPU per source frame, ms: what a frame costs the machine, whichever
    /// node spends it (a node that handles only some frames counts at its share).
    pub cpu_ms_per_frame: f64,
    /// Per node id.
    pub nodes: BTreeMap<String, NodeSummary>,
    /// Every edge between two nodes of this host.
    pub edges: Vec<EdgeSummary>,
}

impl Summary {
    /// A summary of a run of `graph` that ended with `outcome` after `duration`, with no nodes
    /// or edges yet.
    pub fn new(graph: &str, outcome: &Outcome, duration: Duration) -> Summary {
        Summary {
            graph: graph.into(),
            outcome: match outcome {
                Outcome::Completed => "completed".into(),
                Outcome::Stopped(why) => format!("stopped: {why}"),
                Outcome::Failed { node, reason } => format!("failed: node {node:?}: {reason}"),
            },
            duration_s: duration.as_secs_f64(),
            source_frames: 0,
            cpu_ms: 0.0,
            cpu_ms_per_frame: 0.0,
            nodes: BTreeMap::new(),
            edges: Vec::new(),
        }
    }
}

impl Supervisor<'_> {
    pub(super) fn summary(&self, outcome: &Outcome) -> Summary {
        let mut s = Summary::new(self.graph.name(), outcome, self.started.elapsed());
        for p in &self.procs {
            s.nodes.insert(
                p.id.clone(),
                NodeSummary::new(&p.carried, &p.stats, p.restarts),
            );
        }
        s.source_frames = s
            .nodes
            .iter()
            .filter(|(id, _)| self.graph.node(id).is_some_and(|n| n.inputs.is_empty()))
            .map(|(_, n)| n.frames)
            .max()
            .unwrap_or(0);
        s.cpu_ms = s.nodes.values().map(|n| n.cpu_ms).sum();
        if s.source_frames > 0 {
            s.cpu_ms_per_frame = s.cpu_ms / s.source_frames as f64;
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
