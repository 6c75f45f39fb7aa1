//! Per-node statistics that every node publishes to the supervisor over iceoryx2.

use iceoryx2::prelude::ZeroCopySend;

/// Cumulative counters of one node incarnation, published a few times a second and at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("gradeflow.NodeStats.v2")]
pub struct NodeStats {
    pub pid: u32,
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
    /// Acquisition-to-publish latency of this node's outputs (for sinks: to receive).
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub latency_max_ns: u64,
    /// Times of the first and last frame, for the node's own rate.
    pub first_frame_ns: u64,
    pub last_frame_ns: u64,
    /// 1 once the node has sent end-of-stream on all its outputs.
    pub finished: u32,
    pub reserved: u32,
}

impl NodeStats {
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
    pub fn record(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1_000));
    }

    pub fn fill(&self, s: &mut NodeStats) {
        if !self.0.is_empty() {
            s.latency_p50_ns = self.0.value_at_quantile(0.50);
            s.latency_p99_ns = self.0.value_at_quantile(0.99);
            s.latency_max_ns = self.0.max();
        }
    }
}
