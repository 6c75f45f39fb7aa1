//! The receiver's arithmetic.

use crate::{PeerParams, PeerResult};
use std::time::Instant;

/// Collects receipts: latencies of the timed messages and the burst's rate.
pub struct Collector<'a> {
    p: &'a PeerParams,
    lat: Vec<u64>,
    burst_start: Option<Instant>,
    burst_seen: u64,
    seen: u64,
}

impl<'a> Collector<'a> {
    /// An empty collector for the turn `p`.
    pub fn new(p: &'a PeerParams) -> Self {
        Collector {
            p,
            lat: Vec::with_capacity(p.count as usize),
            burst_start: None,
            burst_seen: 0,
            seen: 0,
        }
    }

    /// Record a message sent at `pub_time_ns` and received at `recv_ns`; returns true once
    /// the last one has arrived.
    pub fn record(&mut self, frame_id: u64, pub_time_ns: u64, recv_ns: u64) -> bool {
        self.seen += 1;
        let paced = self.p.warmup + self.p.count;
        if frame_id >= self.p.warmup && frame_id < paced {
            self.lat.push(recv_ns.saturating_sub(pub_time_ns));
        }
        if frame_id >= paced {
            self.burst_start.get_or_insert_with(Instant::now);
            self.burst_seen += 1;
        }
        frame_id + 1 >= self.p.total()
    }

    /// The turn's result: the burst's rate is `(its messages - 1) / time from the first to
    /// now`; the messages not recorded count as lost.
    pub fn finish(self) -> PeerResult {
        let secs = self.burst_start.map_or(0.0, |t| t.elapsed().as_secs_f64());
        PeerResult {
            latencies_ns: self.lat,
            burst_msgs_per_s: if secs > 0.0 {
                (self.burst_seen - 1) as f64 / secs
            } else {
                0.0
            },
            lost: self.p.total().saturating_sub(self.seen),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Role;

    #[test]
    fn times_only_the_timed_messages_and_ends_at_the_last() {
        let p = PeerParams {
            role: Role::Rx,
            bytes: 1,
            count: 2,
            warmup: 1,
            burst: 2,
            period_us: 0,
        };
        let mut c = Collector::new(&p);
        assert!(!c.record(0, 100, 900));
        assert!(!c.record(1, 100, 150));
        assert!(!c.record(2, 100, 130));
        assert!(!c.record(3, 0, 0));
        assert!(c.record(4, 0, 0));
        let r = c.finish();
        assert_eq!(r.latencies_ns, vec![50, 30]);
        assert_eq!(r.lost, 0);
    }

    #[test]
    fn counts_what_never_came_as_lost() {
        let p = PeerParams {
            role: Role::Rx,
            bytes: 1,
            count: 2,
            warmup: 0,
            burst: 3,
            period_us: 0,
        };
        let mut c = Collector::new(&p);
        for id in [0, 1, 3] {
            c.record(id, 0, 0);
        }
        assert_eq!(c.finish().lost, 2);
    }
}
