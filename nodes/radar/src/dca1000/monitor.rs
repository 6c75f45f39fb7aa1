//! What a live capture logs: its statistics now and then at INFO, and a WARN, at most once
//! a second, for whatever went wrong since the last one (card restarts, byte count jumps,
//! discarded or dropped datagrams), so that continuous trouble is loud but never floods.

use super::{CaptureStats, assembler::MAX_FILL_FRAMES};
use std::time::{Duration, Instant};

/// The longest a WARN-worthy event waits to be logged, and the least time between WARNs.
pub const WARN_EVERY: Duration = Duration::from_secs(1);
/// How often the statistics line is logged.
pub const STATS_EVERY: Duration = Duration::from_secs(5);

/// The counters a capture reports: the assembler's and the receive thread's drops.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    /// The assembler's statistics.
    pub assembler: CaptureStats,
    /// Datagrams the receive thread dropped on a full channel.
    pub dropped: u64,
}

/// Logs a capture's statistics every [`STATS_EVERY`], and warns when packets are lost.
pub struct Monitor {
    /// Counts at the last WARN.
    warned: Counts,
    last_warn: Option<Instant>,
    last_stats: Instant,
}

impl Monitor {
    /// A monitor whose first statistics line is due [`STATS_EVERY`] after `now`.
    pub fn new(now: Instant) -> Monitor {
        Monitor {
            warned: Counts::default(),
            last_warn: None,
            last_stats: now,
        }
    }

    /// Log what `now`'s counts call for.
    pub fn update(&mut self, c: &Counts, now: Instant) {
        if now.duration_since(self.last_stats) >= STATS_EVERY {
            self.last_stats = now;
            tracing::info!("capture: {:?}, dropped: {}", c.assembler, c.dropped);
        }
        if self
            .last_warn
            .is_some_and(|t| now.duration_since(t) < WARN_EVERY)
        {
            return;
        }
        if self.warn(c) {
            self.last_warn = Some(now);
        }
    }

    /// WARN about what happened since the last WARN; whether there was anything.
    fn warn(&mut self, c: &Counts) -> bool {
        let warnings = warnings(&self.warned, c);
        for w in &warnings {
            tracing::warn!("capture: {w}");
        }
        self.warned = *c;
        !warnings.is_empty()
    }

    /// The WARNs still held back by the rate limit, and the final statistics line.
    pub fn finish(mut self, c: &Counts) {
        self.warn(c);
        tracing::info!("capture ended: {:?}, dropped: {}", c.assembler, c.dropped);
    }
}

/// What changed for the worse from `was` to `now`, one sentence each.
fn warnings(was: &Counts, now: &Counts) -> Vec<String> {
    let (a, b) = (&was.assembler, &now.assembler);
    let mut out = vec![];
    if b.restarts > a.restarts {
        out.push(format!(
            "the DCA1000 restarted its stream (byte count went back) {} time(s) \
             ({} in all): resynced, frame ids keep counting on",
            b.restarts - a.restarts,
            b.restarts
        ));
    }
    if b.jumps > a.jumps {
        out.push(format!(
            "the byte count jumped more than {MAX_FILL_FRAMES} frames ahead {} time(s), \
             skipping {} bytes ({} in all): resynced at the next frame boundary",
            b.jumps - a.jumps,
            b.jumped_bytes - a.jumped_bytes,
            b.jumps
        ));
    }
    if b.discarded() > a.discarded() {
        out.push(format!(
            "{} datagrams discarded ({} late or duplicated, {} stray, {} malformed); \
             {} in all",
            b.discarded() - a.discarded(),
            b.out_of_order - a.out_of_order,
            b.stray - a.stray,
            b.malformed - a.malformed,
            b.discarded()
        ));
    }
    if now.dropped > was.dropped {
        out.push(format!(
            "{} datagrams dropped: the receive channel was full ({} in all)",
            now.dropped - was.dropped,
            now.dropped
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_of_trouble_is_warned_about_with_its_count_since_the_last_warning() {
        let was = Counts::default();
        assert!(warnings(&was, &was).is_empty());
        let mut now = was;
        now.assembler.restarts = 2;
        now.assembler.out_of_order = 3;
        now.assembler.stray = 1;
        now.dropped = 5;
        let w = warnings(&was, &now);
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w[0].contains("restarted its stream (byte count went back) 2 time(s)"));
        assert!(w[1].starts_with("4 datagrams discarded (3 late or duplicated, 1 stray"));
        assert!(w[2].starts_with("5 datagrams dropped"));
        assert!(warnings(&now, &now).is_empty());
    }
}
