//! What a node reports about itself: the statistics record the supervisor and monitors
//! read, and the exact per-port counters ([`crate::counters`]) that outlive the process.

use super::inputs::InputPort;
use crate::align::Drops;
use crate::counters::{Counters, InputCount};
use crate::stats::{Latency, NodeStats};
use crate::tensor::now_ns;
use crate::transport::Ipc;
use iceoryx2::port::publisher::Publisher;
use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// How often a node publishes its statistics record while it runs.
pub(super) const STATS_INTERVAL: Duration = Duration::from_millis(200);

/// State shared by a node's context, inputs and outputs.
pub(super) struct Accounting {
    pub(super) stats: RefCell<NodeStats>,
    latency: RefCell<Latency>,
    /// Frames published, per opened output.
    pub(super) out_counts: RefCell<Vec<u64>>,
    /// Where the statistics record goes; `None` in a test process, which reads it directly.
    stats_pub: Option<Publisher<Ipc, NodeStats, ()>>,
    last_stats: RefCell<Instant>,
    pub(super) backpressure_drops: Arc<AtomicU64>,
    pub(super) counters: Arc<Counters>,
}

impl Accounting {
    pub(super) fn new(
        stats: NodeStats,
        stats_pub: Option<Publisher<Ipc, NodeStats, ()>>,
        counters: Counters,
    ) -> Accounting {
        Accounting {
            stats: RefCell::new(stats),
            latency: RefCell::new(Latency::default()),
            out_counts: RefCell::new(vec![]),
            stats_pub,
            last_stats: RefCell::new(Instant::now()),
            backpressure_drops: Arc::new(AtomicU64::new(0)),
            counters: Arc::new(counters),
        }
    }

    pub(super) fn record_frame(&self, latency_ns: Option<u64>) {
        let now = now_ns();
        let mut s = self.stats.borrow_mut();
        if s.first_frame_ns == 0 {
            s.first_frame_ns = now;
        }
        s.last_frame_ns = now;
        if let Some(l) = latency_ns {
            self.latency.borrow_mut().record(l);
        }
    }

    /// Count what alignment discarded, per input (`ports[i]` is input i's counter block).
    pub(super) fn add_drops(&self, per_input: &[Drops], ports: &[InputPort]) {
        let mut s = self.stats.borrow_mut();
        for (d, port) in per_input.iter().zip(ports) {
            s.dropped_stale += d.stale;
            s.dropped_unmatched += d.unmatched;
            s.dropped_expired += d.expired;
            self.counters
                .add_input(port.counter, InputCount::Stale, d.stale);
            self.counters
                .add_input(port.counter, InputCount::Unmatched, d.unmatched);
            self.counters
                .add_input(port.counter, InputCount::Expired, d.expired);
        }
    }

    pub(super) fn maybe_publish(&self) {
        if self.last_stats.borrow().elapsed() >= STATS_INTERVAL {
            self.publish();
        }
    }

    pub(super) fn publish(&self) {
        *self.last_stats.borrow_mut() = Instant::now();
        let s = self.snapshot();
        if let Some(publisher) = &self.stats_pub
            && let Err(e) = publisher.send_copy(s)
        {
            tracing::debug!("cannot publish stats: {e:?}");
        }
    }

    /// The statistics record as of now.
    pub(super) fn snapshot(&self) -> NodeStats {
        let mut s = *self.stats.borrow();
        s.frames_out = self.out_counts.borrow().iter().copied().max().unwrap_or(0);
        s.dropped_backpressure = self.backpressure_drops.load(Ordering::Relaxed);
        self.latency.borrow().fill(&mut s);
        s
    }
}
