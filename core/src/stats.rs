//! Per-node statistics that every node publishes to the supervisor over iceoryx2.

use iceoryx2::prelude::ZeroCopySend;

/// Cumulative counters of one node incarnation, published a few times a second and at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("gradeflow.NodeStats.v2")]
pub struct NodeStats {
    /// Process id of the node incarnation.
    pub pid: u32,
    /// Restart epoch of the incarnation (0 for the first start, then one more per restart).
    pub epoch: u32,
    /// Input sets delivered to the node.
    pub frames_in: u64,
    /// Frames published (the most on any one output).
    pub frames_out: u64,
    /// Lost in an iceoryx2 latest-only ring before the node saw them (sequence gaps).
    pub dropped_overflow: u64,
    /// Discarded by the node because a newer frame was queued (latest-only inputs).
    pub dropped_stale: u64,
    /// Discarded because partner frames never arrived (multi-input alignment).
    pub dropped_unmatched: u64,
    /// Samples a lossless consumer never got because the producer gave up (shutdown).
    pub dropped_backpressure: u64,
    /// Received tensors rejected as malformed (bad header, wrong dtype or shape).
    pub dropped_malformed: u64,
    /// Lost between hosts: sequence gaps on a Zenoh link, or frames no remote host took.
    pub dropped_remote: u64,
    /// Older than an input's age bound (`max_age_ms`) before it could be delivered.
    pub dropped_expired: u64,
    /// Median acquisition-to-publish latency of this node's outputs (for sinks: to
    /// receive), ns.
    pub latency_p50_ns: u64,
    /// 99th percentile of the same latency, ns.
    pub latency_p99_ns: u64,
    /// Largest such latency seen, ns.
    pub latency_max_ns: u64,
    /// When the node handled its first frame, ns since the UNIX epoch (0: none yet); with
    /// `last_frame_ns`, the node's own rate.
    pub first_frame_ns: u64,
    /// When the node handled its latest frame, ns since the UNIX epoch.
    pub last_frame_ns: u64,
    /// 1 once the node has sent end-of-stream on all its outputs.
    pub finished: u32,
    /// Always 0; pads the record to a multiple of 8 bytes.
    pub reserved: u32,
}

impl NodeStats {
    /// Frames discarded for any reason: the sum of the `dropped_*` counters.
    pub fn dropped(&self) -> u64 {
        self.dropped_overflow
            + self.dropped_stale
            + self.dropped_unmatched
            + self.dropped_backpressure
            + self.dropped_malformed
            + self.dropped_remote
            + self.dropped_expired
    }

    /// Frames this node handled: published, or received for a sink.
    pub fn frames(&self) -> u64 {
        if self.frames_out > 0 {
            self.frames_out
        } else {
            self.frames_in
        }
    }
}

/// Latency recorder: an HDR histogram from 1 µs to 1 h with 3 significant digits.
pub struct Latency(hdrhistogram::Histogram<u64>);

impl Default for Latency {
    fn default() -> Self {
        Latency(
            hdrhistogram::Histogram::new_with_bounds(1_000, 3_600_000_000_000, 3)
                .expect("valid bounds"),
        )
    }
}

impl Latency {
    /// Record one latency in ns (clamped to the histogram's 1 µs .. 1 h range).
    pub fn record(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1_000));
    }

    /// Write the p50, p99 and max into `s` (left as they are while nothing was recorded).
    pub fn fill(&self, s: &mut NodeStats) {
        if !self.0.is_empty() {
            s.latency_p50_ns = self.0.value_at_quantile(0.50);
            s.latency_p99_ns = self.0.value_at_quantile(0.99);
            s.latency_max_ns = self.0.max();
        }
    }
}
