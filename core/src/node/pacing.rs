//! Pacing sources: a [`Pacer`] that emits frames at a rate, a [`ReplayClock`] that replays
//! a recording's timing, and where either resumes after the node restarts. The schedules
//! are plain values computed from a given `now`, so they are tested without sleeping; the
//! [`NodeContext`] methods add the sleeping and the stop and frame-limit checks.

use super::context::NodeContext;
use super::meta::FrameMeta;
use crate::counters::{OutputCount, Snapshot};
use crate::graph::Overflow;
use crate::tensor::now_ns;
use std::time::{Duration, Instant};

/// The longest a pacer or replay clock waits: a source slower than a frame a day is stopped
/// in all but name, and the cap keeps a tiny rate or speed from overflowing the clock.
const MAX_CLOCK_WAIT: Duration = Duration::from_secs(24 * 3600);

/// `secs` as a wait, capped at [`MAX_CLOCK_WAIT`].
fn clock_duration(secs: f64) -> Duration {
    Duration::try_from_secs_f64(secs)
        .unwrap_or(MAX_CLOCK_WAIT)
        .min(MAX_CLOCK_WAIT)
}

/// Where an earlier incarnation of a node stopped: the next frame id it would have sent.
fn resume_point(snapshot: &Snapshot) -> Option<u64> {
    (0..snapshot.outputs.len())
        .map(|o| snapshot.output(o, OutputCount::NextFrameId))
        .max()
        .filter(|next| *next > 0)
}

/// Yields source frame ids at a fixed rate (see [`NodeContext::pacer`]): frame `n` is due
/// at `anchor + n·period`, on slots that are whole periods since the UNIX epoch.
pub struct Pacer {
    period: Duration,
    /// When frame 0 is due: the first slot from the graph's clock origin.
    anchor: Instant,
    frame: u64,
}

impl Pacer {
    /// A pacer at `rate_hz` (0: as fast as consumers take frames) whose frame 0 is due at
    /// the first slot from `origin_ns` (wall clock; `now_ns` when none is given), `now_ns`
    /// being the wall clock at `now`. A restarted source goes on at `resume`, or, when its
    /// consumers are all latest-only (`free_running`), at the slot in progress if that is
    /// later: nothing held its partners back while it was down.
    fn new(
        rate_hz: f64,
        resume: Option<u64>,
        free_running: bool,
        origin_ns: Option<u64>,
        now: Instant,
        now_ns: u64,
    ) -> Pacer {
        let period = if rate_hz > 0.0 {
            clock_duration(1.0 / rate_hz)
        } else {
            Duration::ZERO
        };
        let p = period.as_nanos() as u64;
        let origin_ns = origin_ns.unwrap_or(now_ns);
        let anchor_ns = match p {
            0 => origin_ns,
            p => origin_ns.div_ceil(p).saturating_mul(p),
        };
        let anchor = if anchor_ns >= now_ns {
            now + Duration::from_nanos(anchor_ns - now_ns)
        } else {
            now.checked_sub(Duration::from_nanos(now_ns - anchor_ns))
                .unwrap_or(now)
        };
        let mut frame = resume.unwrap_or(0);
        if let Some(next) = resume
            && free_running
            && p > 0
        {
            let slot = now.saturating_duration_since(anchor).as_nanos() / u128::from(p);
            frame = next.max(slot as u64);
        }
        Pacer {
            period,
            anchor,
            frame,
        }
    }

    /// When the next frame is due.
    fn due(&self) -> Instant {
        let offset = (self.period.as_nanos() as u64).saturating_mul(self.frame);
        self.anchor + Duration::from_nanos(offset)
    }

    /// How long until the next frame is due. A late source owes the frames it is behind on
    /// and takes them at once: each keeps its id's slot, so partners keep pairing the same
    /// instants, and a latest-only consumer drops (and counts) what it has no use for.
    fn wait(&self, now: Instant) -> Duration {
        self.due().saturating_duration_since(now)
    }

    /// Take the next frame.
    fn take(&mut self) -> u64 {
        self.frame += 1;
        self.frame - 1
    }
}

/// Paces a recorded session (see [`NodeContext::replay_clock`]).
pub struct ReplayClock {
    /// Recorded times in seconds, non-decreasing, any origin.
    times: Vec<f64>,
    /// Gap between the last record of a pass and the first of the next.
    period: f64,
    speed: f64,
    looping: bool,
    started: Instant,
    /// Recorded time at the start of the current pass, relative to the first record.
    pass_offset: f64,
    index: usize,
    frame: u64,
}

/// The record a replay clock gives next.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Due {
    frame: u64,
    index: usize,
    /// When it is due after the clock's start; `None` at speed 0 (as fast as taken).
    at: Option<Duration>,
}

impl ReplayClock {
    /// A clock started at `now`; `resume` is the frame an earlier incarnation stopped
    /// before, whose record is then due at once.
    fn new(
        times: Vec<f64>,
        period: f64,
        speed: f64,
        looping: bool,
        resume: Option<u64>,
        now: Instant,
    ) -> ReplayClock {
        let mut clock = ReplayClock {
            times,
            period,
            speed,
            looping,
            started: now,
            pass_offset: 0.0,
            index: 0,
            frame: 0,
        };
        if let Some(next) = resume
            && !clock.times.is_empty()
        {
            let len = clock.times.len() as u64;
            let (pass, index) = if looping {
                (next / len, next % len)
            } else {
                (0, next.min(len))
            };
            clock.frame = next;
            clock.index = index as usize;
            clock.pass_offset = pass as f64 * clock.span();
            if let Some(at) = clock.at() {
                clock.started = now.checked_sub(at).unwrap_or(now);
            }
        }
        clock
    }

    /// Recorded time of one pass, the gap to the next included.
    fn span(&self) -> f64 {
        self.times[self.times.len() - 1] - self.times[0] + self.period
    }

    /// When the current record is due after the start, at a speed above 0.
    fn at(&self) -> Option<Duration> {
        if self.speed <= 0.0 || self.index >= self.times.len() {
            return None;
        }
        let at = self.pass_offset + self.times[self.index] - self.times[0];
        Some(clock_duration(at.max(0.0) / self.speed))
    }

    /// The next record, starting the next pass of a looping replay; `None` at the end or
    /// at `frame_limit`. It stays next until [`advance`](Self::advance).
    fn upcoming(&mut self, frame_limit: Option<u64>) -> Option<Due> {
        if self.times.is_empty() || frame_limit.is_some_and(|n| self.frame >= n) {
            return None;
        }
        if self.index == self.times.len() {
            if !self.looping {
                return None;
            }
            self.pass_offset += self.span();
            self.index = 0;
        }
        Some(Due {
            frame: self.frame,
            index: self.index,
            at: self.at(),
        })
    }

    fn advance(&mut self) {
        self.frame += 1;
        self.index += 1;
    }
}

impl NodeContext {
    /// A pacer for sources: yields frame ids at `rate_hz` (0 = as fast as consumers take
    /// them) until stopped or the supervisor's frame limit is reached.
    ///
    /// Frame `n` is due `n` periods after the first slot of the run (slots are whole periods
    /// since the UNIX epoch; the run starts at the supervisor's clock origin, or at this
    /// call for a node started by hand). So the graph's sources at one rate acquire frame
    /// `n` at the same instant, however long each took to start, the way a rig triggers
    /// its sensors from one clock, and a node pairing them waits for no offset between them.
    ///
    /// A restarted source resumes its frame ids after the last frame its predecessor sent,
    /// so consumers pair its frames with its partner sources' again. With a lossless
    /// consumer it goes on from there, catching up: back-pressure held its partners back
    /// while it was down, at about the same frame. With only latest-only consumers nothing
    /// held them, so it skips the slots that passed while it was down and keeps the ids its
    /// partners give the same instants.
    pub fn pacer(&self, rate_hz: f64) -> Pacer {
        let resume = resume_point(&self.accounting.counters.snapshot());
        let free_running = !self.has_lossless_consumer();
        Pacer::new(
            rate_hz,
            resume,
            free_running,
            self.clock_origin_ns,
            Instant::now(),
            now_ns(),
        )
    }

    /// The first frame id for a source that numbers its own frames (a live capture): 0 on
    /// a first start, else the one after the last frame an earlier incarnation sent, so
    /// frame ids never go backwards or repeat across restarts.
    pub fn first_frame_id(&self) -> u64 {
        resume_point(&self.accounting.counters.snapshot()).unwrap_or(0)
    }

    /// Whether any consumer of this node's outputs is lossless (back-pressure).
    fn has_lossless_consumer(&self) -> bool {
        self.spec().outputs.keys().any(|out| {
            self.graph
                .consumers(self.id(), out)
                .iter()
                .any(|c| c.spec.overflow == Overflow::Block)
        })
    }

    /// The next source frame from `pacer`, or `None` when the node should stop.
    pub fn next_frame(&self, pacer: &mut Pacer) -> Option<FrameMeta> {
        let wait = pacer.wait(Instant::now());
        if self.frame_limit.is_some_and(|n| pacer.frame >= n) || !self.sleep(wait) {
            return None;
        }
        Some(FrameMeta::acquired_now(pacer.take()))
    }

    /// A clock for replaying records stamped `times` (seconds) at `speed` × the recorded
    /// rate (0: as fast as consumers take them), optionally looping with `period` between
    /// passes. A restarted replay resumes after the last record its predecessor sent.
    pub fn replay_clock(
        &self,
        times: Vec<f64>,
        period: f64,
        speed: f64,
        looping: bool,
    ) -> ReplayClock {
        let resume = resume_point(&self.accounting.counters.snapshot());
        ReplayClock::new(times, period, speed, looping, resume, Instant::now())
    }

    /// The next record to replay, `(frame id, index into the recording)`, when it is due;
    /// `None` at the end, on a stop request or at the supervisor's frame limit. Frame ids
    /// keep counting across passes.
    pub fn next_record(&self, clock: &mut ReplayClock) -> Option<(u64, usize)> {
        let due = clock.upcoming(self.frame_limit)?;
        let keep_going = match due.at {
            Some(at) => self.sleep(at.saturating_sub(clock.started.elapsed())),
            None => self.running(),
        };
        if !keep_going {
            return None;
        }
        clock.advance();
        Some((due.frame, due.index))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::counters::Counters;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_pacer_keeps_its_rate_on_the_slots_and_a_late_source_catches_up() {
        let t0 = Instant::now();
        // The run's clock origin is 30 ms into a 100 ms slot: frame 0 is due 70 ms after t0.
        let origin = 5_030_000_000;
        let mut p = Pacer::new(10.0, None, false, Some(origin), t0, origin);
        assert_eq!(p.wait(t0), 70 * MS);
        assert_eq!(p.take(), 0);
        assert_eq!(p.wait(t0 + 70 * MS), 100 * MS);
        assert_eq!(p.wait(t0 + 100 * MS), 70 * MS);
        assert_eq!(p.take(), 1);
        // At 520 ms frames 2, 3 and 4 (due at 270, 370, 470 ms) are late: each is owed, so
        // they are due at once, and frame 5 on its slot.
        for n in 2..5 {
            assert_eq!(p.wait(t0 + 520 * MS), Duration::ZERO);
            assert_eq!(p.take(), n);
        }
        assert_eq!(p.wait(t0 + 520 * MS), 50 * MS);
    }

    #[test]
    fn sources_of_one_run_started_apart_acquire_each_frame_at_the_same_instant() {
        let t0 = Instant::now();
        let origin = 7_020_000_000;
        let a = Pacer::new(10.0, None, false, Some(origin), t0, origin + 5_000_000);
        let t1 = t0 + 255 * MS;
        let mut b = Pacer::new(10.0, None, false, Some(origin), t1, origin + 260_000_000);
        assert_eq!(a.anchor, b.anchor);
        assert_eq!(
            a.anchor,
            t0 + 75 * MS,
            "the first 100 ms slot of the wall clock"
        );
        // b started 180 ms after frame 0 was due: it owes frames 0 and 1 at once, then
        // keeps a's slots.
        for n in 0..2 {
            assert_eq!(b.wait(t1), Duration::ZERO);
            assert_eq!(b.take(), n);
        }
        assert_eq!(b.wait(t1), 20 * MS);
        assert_eq!(b.due(), a.anchor + 200 * MS);
        // Without an origin (a node started by hand) the run starts at the first slot from now.
        let alone = Pacer::new(10.0, None, false, None, t0, 7_000_000_000);
        assert_eq!(alone.anchor, t0);
    }

    #[test]
    fn rate_zero_never_waits_and_a_tiny_rate_is_capped() {
        let t0 = Instant::now();
        let mut p = Pacer::new(0.0, None, true, None, t0, 0);
        p.take();
        assert_eq!(p.wait(t0), Duration::ZERO);
        let slow = Pacer::new(1e-300, None, true, None, t0, 0);
        assert_eq!(slow.period, MAX_CLOCK_WAIT);
        assert_eq!(clock_duration(f64::INFINITY), MAX_CLOCK_WAIT);
        assert_eq!(clock_duration(0.25), 250 * MS);
    }

    #[test]
    fn a_restarted_source_resumes_after_its_last_frame_or_skips_the_slots_it_missed() {
        let t0 = Instant::now();
        let origin = 1_000_000_000;
        // Frame 39 was the last sent; the restart comes 5.4 s into the run, in frame 54's slot.
        let restarted = |free_running| {
            let p = Pacer::new(
                10.0,
                Some(40),
                free_running,
                Some(origin),
                t0,
                origin + 5_400_000_000,
            );
            p.frame
        };
        assert_eq!(restarted(false), 40, "held back by a lossless consumer");
        assert_eq!(restarted(true), 54);
        // A restart within the slot of the last frame sent still moves on by one.
        let soon = Pacer::new(
            10.0,
            Some(40),
            true,
            Some(origin),
            t0,
            origin + 3_950_000_000,
        );
        assert_eq!(soon.frame, 40);
        // As fast as taken, nothing to skip.
        let fast = Pacer::new(
            0.0,
            Some(40),
            true,
            Some(origin),
            t0,
            origin + 5_400_000_000,
        );
        assert_eq!(fast.frame, 40);
    }

    #[test]
    fn the_resume_point_is_the_furthest_output() {
        let counters = Counters::in_memory(1, 2);
        assert_eq!(resume_point(&counters.snapshot()), None);
        counters.set_output(0, OutputCount::NextFrameId, 7);
        counters.set_output(1, OutputCount::NextFrameId, 9);
        assert_eq!(resume_point(&counters.snapshot()), Some(9));
    }

    fn all(clock: &mut ReplayClock, limit: Option<u64>, max: usize) -> Vec<Due> {
        let mut out = vec![];
        while out.len() < max
            && let Some(d) = clock.upcoming(limit)
        {
            out.push(d);
            clock.advance();
        }
        out
    }

    #[test]
    fn a_replay_keeps_the_recorded_timing_at_its_speed() {
        let t0 = Instant::now();
        let mut c = ReplayClock::new(vec![10.0, 10.1, 10.3], 0.2, 2.0, false, None, t0);
        let due = all(&mut c, None, 10);
        let at: Vec<_> = due.iter().map(|d| d.at).collect();
        assert_eq!(at, [Some(Duration::ZERO), Some(50 * MS), Some(150 * MS)]);
        assert_eq!(due.last().map(|d| (d.frame, d.index)), Some((2, 2)));
        let mut fast = ReplayClock::new(vec![0.0, 5.0], 0.0, 0.0, false, None, t0);
        assert!(all(&mut fast, None, 10).iter().all(|d| d.at.is_none()));
    }

    #[test]
    fn a_looping_replay_counts_frames_across_passes_with_the_gap_between() {
        let t0 = Instant::now();
        let mut c = ReplayClock::new(vec![0.0, 0.1, 0.3], 0.2, 1.0, true, None, t0);
        let due = all(&mut c, Some(7), 100);
        assert_eq!(due.len(), 7, "the frame limit ends a looping replay");
        let d = due[4];
        assert_eq!((d.frame, d.index), (4, 1));
        // The second pass starts 0.3 + 0.2 s in.
        assert_eq!(d.at, Some(600 * MS));
    }

    #[test]
    fn a_resumed_replay_goes_on_with_the_next_record_due_at_once() {
        let t0 = Instant::now() + Duration::from_secs(10);
        let mut c = ReplayClock::new(vec![0.0, 0.1, 0.3], 0.2, 2.0, true, Some(4), t0);
        let d = c.upcoming(None).unwrap();
        assert_eq!((d.frame, d.index), (4, 1));
        // Pass 1, record 1: (0.5 + 0.1) s at speed 2, so the clock started 300 ms ago.
        assert_eq!(d.at, Some(300 * MS));
        assert_eq!(t0 - c.started, 300 * MS);
        let mut done = ReplayClock::new(vec![0.0, 0.1, 0.3], 0.2, 2.0, false, Some(5), t0);
        assert_eq!(
            done.upcoming(None),
            None,
            "a finished replay stays finished"
        );
    }
}
