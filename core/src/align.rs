//! Aligning a node's inputs by frame id (like ROS message_filters' exact-time policy).
//!
//! Each input queues what it received. A frame id present on every input makes a complete
//! set. Lossless inputs take the oldest complete set; if any input is latest-only, the
//! newest complete set wins and older ones are dropped as stale. Frames whose partners do
//! not arrive within the timeout (or whose partner input has ended) are dropped or, with
//! the `partial` policy, delivered without them. Every discarded frame is counted, per
//! input, so each edge of the graph can be balanced.
//!
//! Frame ids on one input only ever increase: producers number frames in order, and a
//! restarted source resumes after its last frame. Where inputs are paired, a frame that
//! breaks that order is dropped as stale; and a frame older than the newest one a
//! partner input has already taken in can never be completed, so it is settled at once
//! instead of after the timeout. That is what lets a consumer realign within a frame after
//! one of its producers restarts, however far apart the restart put its inputs.

use crate::graph::AlignPolicy;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

struct Pending<T> {
    frame_id: u64,
    arrived: Instant,
    /// When the frame passes its input's age bound.
    expires: Option<Instant>,
    item: T,
}

/// Frames discarded, by reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Drops {
    /// A newer frame was available on a latest-only input, or the frame came after a
    /// newer one on its input (a repeat, or a partner of a set already settled).
    pub stale: u64,
    /// Partner frames never arrived.
    pub unmatched: u64,
    /// Older than its input's age bound (`max_age_ms`) before it could be delivered.
    pub expired: u64,
}

impl Drops {
    /// Every frame discarded, whatever the reason.
    pub fn total(&self) -> u64 {
        self.stale + self.unmatched + self.expired
    }
}

impl std::ops::AddAssign for Drops {
    fn add_assign(&mut self, o: Drops) {
        self.stale += o.stale;
        self.unmatched += o.unmatched;
        self.expired += o.expired;
    }
}

/// How one input is aligned.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputPolicy {
    /// Latest-only: the newest complete set wins, older frames are stale.
    pub latest: bool,
    /// Under the `partial` policy, a set missing this input is discarded, not delivered.
    pub required: bool,
    /// Frames older than this (acquisition to now) are dropped instead of delivered.
    pub max_age: Option<Duration>,
}

/// One aligned set: an entry per input, `None` only in partial sets (and, from an
/// [`Aligner::unaligned`], on every input but the one the frame came from).
#[derive(Debug)]
pub struct Aligned<T> {
    /// The frame id every item of the set carries.
    pub frame_id: u64,
    /// One entry per input, in the order the inputs were given to [`Aligner::new`].
    pub items: Vec<Option<T>>,
    /// Delivered without some partner under the `partial` policy; the input set's meta then
    /// carries `PARTIAL_INPUTS`. Never set by an unaligned aligner.
    pub partial: bool,
}

/// Aligns a node's inputs by frame id: frames go in per input ([`push`](Self::push)), complete
/// (or, under `partial`, settled) sets come out ([`next`](Self::next)).
pub struct Aligner<T> {
    queues: Vec<VecDeque<Pending<T>>>,
    inputs: Vec<InputPolicy>,
    ended: Vec<bool>,
    /// The newest frame id each input has taken in.
    newest: Vec<Option<u64>>,
    /// The newest frame id delivered or discarded as a set.
    settled: Option<u64>,
    /// Discarded since the last [`take_drops`](Self::take_drops), per input.
    drops: Vec<Drops>,
    capacity: usize,
    timeout: Duration,
    policy: AlignPolicy,
    /// Deliver every frame on its own, in arrival order, without waiting for partners.
    unaligned: bool,
}

impl<T> Aligner<T> {
    /// `capacity` bounds each queue (iceoryx2 limits how many samples a subscriber may hold).
    pub fn new(
        inputs: Vec<InputPolicy>,
        capacity: usize,
        timeout: Duration,
        policy: AlignPolicy,
    ) -> Self {
        let n = inputs.len();
        Aligner {
            queues: (0..n).map(|_| VecDeque::new()).collect(),
            inputs,
            ended: vec![false; n],
            newest: vec![None; n],
            settled: None,
            drops: vec![Drops::default(); n],
            capacity: capacity.max(1),
            timeout,
            policy,
            unaligned: false,
        }
    }

    /// An aligner that does not align: every frame of every input is delivered alone, in
    /// arrival order (for recorders and viewers, which must see frames that have no
    /// partners, from producers with unrelated frame ids).
    pub fn unaligned(inputs: usize, capacity: usize) -> Self {
        Aligner {
            unaligned: true,
            ..Aligner::new(
                vec![InputPolicy::default(); inputs],
                capacity,
                Duration::ZERO,
                AlignPolicy::Partial,
            )
        }
    }

    /// Whether input `port` may take another frame without dropping one.
    pub fn has_room(&self, port: usize) -> bool {
        self.queues[port].len() < self.capacity
    }

    /// Frames input `port` holds that are not yet delivered or discarded.
    pub fn queued(&self, port: usize) -> usize {
        self.queues[port].len()
    }

    /// Queue a frame that was acquired `age` ago. A full queue drops its oldest frame; a
    /// frame already past its input's age bound, or not newer than what the input or the
    /// aligner has already settled, is discarded at once.
    pub fn push(&mut self, port: usize, frame_id: u64, item: T, age: Duration, now: Instant) {
        let drops = &mut self.drops[port];
        // Order matters only where frames are paired: a single input delivers what comes.
        if !self.unaligned && self.queues.len() > 1 {
            let behind = |seen: Option<u64>| seen.is_some_and(|s| frame_id <= s);
            if behind(self.newest[port]) || behind(self.settled) {
                drops.stale += 1;
                return;
            }
            self.newest[port] = Some(frame_id);
        }
        let max_age = self.inputs[port].max_age;
        if max_age.is_some_and(|m| age >= m) {
            drops.expired += 1;
            return;
        }
        let q = &mut self.queues[port];
        while q.len() >= self.capacity {
            q.pop_front();
            drops.stale += 1;
        }
        q.push_back(Pending {
            frame_id,
            arrived: now,
            expires: max_age.map(|m| now + (m - age)),
            item,
        });
    }

    /// The input will deliver nothing more.
    pub fn end(&mut self, port: usize) {
        self.ended[port] = true;
    }

    /// Input `port` has ended and everything it queued has been handed out.
    pub fn drained(&self, port: usize) -> bool {
        self.ended[port] && self.queues[port].is_empty()
    }

    /// Every input has ended and nothing is left to deliver.
    pub fn finished(&self) -> bool {
        self.ended.iter().all(|e| *e) && self.queues.iter().all(VecDeque::is_empty)
    }

    /// When the next queued frame times out or passes its age bound, if any is queued.
    pub fn next_deadline(&self) -> Option<Instant> {
        let timeouts = self
            .queues
            .iter()
            .filter_map(|q| q.front().map(|p| p.arrived + self.timeout));
        let ages = self.queues.iter().flatten().filter_map(|p| p.expires);
        timeouts.chain(ages).min()
    }

    /// What was discarded since the last call, per input.
    pub fn take_drops(&mut self) -> Vec<Drops> {
        std::mem::replace(&mut self.drops, vec![Drops::default(); self.queues.len()])
    }

    /// The next set to deliver, if one is ready. What was discarded on the way is added to
    /// [`take_drops`](Self::take_drops).
    pub fn next(&mut self, now: Instant) -> Option<Aligned<T>> {
        self.expire(now);
        // Nothing to pair: a single lossless input is first in, first out.
        let fifo = self.queues.len() == 1 && !self.inputs[0].latest;
        if self.unaligned || fifo {
            return self.take_oldest();
        }
        loop {
            if let Some(set) = self.take_complete() {
                return Some(set);
            }
            // The oldest queued frame that can no longer be completed.
            let oldest = self.oldest_settled(now)?;
            let set = self.take(oldest, true);
            let usable = self.policy == AlignPolicy::Partial
                && set
                    .items
                    .iter()
                    .zip(&self.inputs)
                    .all(|(item, input)| item.is_some() || !input.required);
            if usable {
                return Some(set);
            }
            for (drops, item) in self.drops.iter_mut().zip(&set.items) {
                drops.unmatched += u64::from(item.is_some());
            }
        }
    }

    /// Drop every queued frame past its age bound.
    fn expire(&mut self, now: Instant) {
        for (q, drops) in self.queues.iter_mut().zip(&mut self.drops) {
            let before = q.len();
            q.retain(|p| p.expires.is_none_or(|e| e > now));
            drops.expired += (before - q.len()) as u64;
        }
    }

    fn take_complete(&mut self) -> Option<Aligned<T>> {
        let (first, rest) = self.queues.split_first()?;
        let complete = first
            .iter()
            .map(|p| p.frame_id)
            .filter(|f| rest.iter().all(|q| q.iter().any(|p| p.frame_id == *f)));
        let latest_any = self.inputs.iter().any(|i| i.latest);
        let chosen = if latest_any {
            complete.max()?
        } else {
            complete.min()?
        };
        for (q, drops) in self.queues.iter_mut().zip(&mut self.drops) {
            let before = q.len();
            q.retain(|p| p.frame_id >= chosen);
            // Older frames were either superseded (latest-only) or never completed.
            let discarded = (before - q.len()) as u64;
            if latest_any {
                drops.stale += discarded;
            } else {
                drops.unmatched += discarded;
            }
        }
        Some(self.take(chosen, false))
    }

    fn take_oldest(&mut self) -> Option<Aligned<T>> {
        let (port, _) = self
            .queues
            .iter()
            .enumerate()
            .filter_map(|(i, q)| q.front().map(|p| (i, p.arrived)))
            .min_by_key(|(_, arrived)| *arrived)?;
        let p = self.queues[port].pop_front()?;
        let mut items: Vec<Option<T>> = (0..self.queues.len()).map(|_| None).collect();
        items[port] = Some(p.item);
        Some(Aligned {
            frame_id: p.frame_id,
            items,
            partial: false,
        })
    }

    /// The oldest queued frame that timed out or that a partner input can no longer
    /// deliver: the partner has ended, or has already taken in a newer frame.
    fn oldest_settled(&self, now: Instant) -> Option<u64> {
        let unreachable = |i: usize, f: u64| {
            self.queues.iter().enumerate().any(|(j, q)| {
                j != i
                    && (self.ended[j] || self.newest[j].is_some_and(|n| n > f))
                    && !q.iter().any(|p| p.frame_id == f)
            })
        };
        self.queues
            .iter()
            .enumerate()
            .filter_map(|(i, q)| q.front().map(|p| (i, p)))
            .filter(|(i, p)| {
                now.duration_since(p.arrived) >= self.timeout || unreachable(*i, p.frame_id)
            })
            .min_by_key(|(_, p)| p.arrived)
            .map(|(_, p)| p.frame_id)
    }

    fn take(&mut self, frame_id: u64, partial: bool) -> Aligned<T> {
        self.settled = self.settled.max(Some(frame_id));
        let items = self
            .queues
            .iter_mut()
            .map(|q| {
                let i = q.iter().position(|p| p.frame_id == frame_id)?;
                q.remove(i).map(|p| p.item)
            })
            .collect();
        Aligned {
            frame_id,
            items,
            partial,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AGE: Duration = Duration::ZERO;

    fn policies(latest: &[bool]) -> Vec<InputPolicy> {
        latest
            .iter()
            .map(|&latest| InputPolicy {
                latest,
                ..InputPolicy::default()
            })
            .collect()
    }

    fn aligner(latest: &[bool], policy: AlignPolicy) -> Aligner<u64> {
        Aligner::new(policies(latest), 8, Duration::from_millis(100), policy)
    }

    fn total(drops: &[Drops]) -> Drops {
        let mut t = Drops::default();
        for d in drops {
            t += *d;
        }
        t
    }

    #[test]
    fn unaligned_delivers_every_frame_alone_in_arrival_order() {
        let mut a = Aligner::unaligned(2, 8);
        let t = Instant::now();
        a.push(0, 7, 70, AGE, t);
        a.push(1, 3, 30, AGE, t + Duration::from_millis(1));
        a.push(0, 8, 80, AGE, t + Duration::from_millis(2));
        a.push(0, 2, 20, AGE, t + Duration::from_millis(3));
        let mut got = vec![];
        while let Some(set) = a.next(t) {
            assert_eq!(set.items.iter().flatten().count(), 1);
            got.push((
                set.frame_id,
                set.items.into_iter().flatten().next().unwrap(),
            ));
        }
        assert_eq!(total(&a.take_drops()), Drops::default());
        assert_eq!(got, vec![(7, 70), (3, 30), (8, 80), (2, 20)]);
    }

    #[test]
    fn single_lossless_input_is_fifo() {
        let mut a = aligner(&[false], AlignPolicy::Drop);
        let t = Instant::now();
        for f in 0..3 {
            a.push(0, f, f, AGE, t);
        }
        let got: Vec<u64> = (0..3).map(|_| a.next(t).unwrap().frame_id).collect();
        assert_eq!(got, vec![0, 1, 2]);
        assert!(a.next(t).is_none());
    }

    #[test]
    fn single_latest_input_takes_newest_and_counts_stale() {
        let mut a = aligner(&[true], AlignPolicy::Drop);
        let t = Instant::now();
        for f in 0..5 {
            a.push(0, f, f, AGE, t);
        }
        assert_eq!(a.next(t).unwrap().frame_id, 4);
        assert_eq!(a.take_drops()[0].stale, 4);
    }

    #[test]
    fn two_inputs_pair_by_frame_id_out_of_order() {
        let mut a = aligner(&[false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 1, 10, AGE, t);
        a.push(0, 2, 20, AGE, t);
        assert!(a.next(t).is_none());
        a.push(1, 1, 11, AGE, t);
        a.push(1, 2, 21, AGE, t);
        let s = a.next(t).unwrap();
        assert_eq!((s.frame_id, s.items), (1, vec![Some(10), Some(11)]));
        let s = a.next(t).unwrap();
        assert_eq!((s.frame_id, s.items), (2, vec![Some(20), Some(21)]));
    }

    #[test]
    fn missing_partner_is_dropped_after_timeout() {
        let mut a = aligner(&[false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 7, 70, AGE, t);
        assert!(a.next(t + Duration::from_millis(50)).is_none());
        assert!(a.next(t + Duration::from_millis(150)).is_none());
        assert_eq!(a.take_drops()[0].unmatched, 1);
        assert!(a.next_deadline().is_none());
    }

    #[test]
    fn a_partial_set_without_a_required_input_is_discarded_and_counted() {
        let inputs = vec![
            InputPolicy {
                required: true,
                ..InputPolicy::default()
            },
            InputPolicy::default(),
        ];
        let mut a = Aligner::new(inputs, 8, Duration::from_millis(100), AlignPolicy::Partial);
        let t = Instant::now();
        a.push(1, 7, 70, AGE, t);
        a.push(0, 8, 80, AGE, t + Duration::from_millis(10));
        let set = a
            .next(t + Duration::from_millis(150))
            .expect("frame 8 without its optional partner");
        assert_eq!((set.frame_id, set.partial), (8, true));
        assert_eq!(
            a.take_drops()[1].unmatched,
            1,
            "frame 7 had only the optional input"
        );
    }

    #[test]
    fn missing_partner_is_delivered_partial_when_asked() {
        let mut a = aligner(&[false, false], AlignPolicy::Partial);
        let t = Instant::now();
        a.push(1, 7, 71, AGE, t);
        let s = a.next(t + Duration::from_millis(150)).unwrap();
        assert!(s.partial);
        assert_eq!(s.items, vec![None, Some(71)]);
    }

    #[test]
    fn a_skipped_frame_is_counted_when_a_later_one_completes() {
        let mut a = aligner(&[false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 1, 1, AGE, t);
        a.push(0, 2, 2, AGE, t);
        a.push(1, 2, 2, AGE, t);
        assert_eq!(a.next(t).unwrap().frame_id, 2);
        assert_eq!(a.take_drops()[0].unmatched, 1);
    }

    #[test]
    fn ended_partner_releases_waiting_frames() {
        let mut a = aligner(&[false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 3, 3, AGE, t);
        a.end(1);
        assert!(a.next(t).is_none());
        assert_eq!(a.take_drops()[0].unmatched, 1);
        a.end(0);
        assert!(a.finished());
    }

    #[test]
    fn an_ended_input_does_not_release_frames_its_partner_may_still_deliver() {
        let mut a = aligner(&[false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 5, 5, AGE, t);
        a.end(0);
        // Input 1 has not ended: frame 5 may still arrive on it.
        assert!(a.next(t).is_none());
        assert_eq!(total(&a.take_drops()), Drops::default());
        a.push(1, 5, 5, AGE, t);
        assert!(!a.drained(0), "frame 5 of input 0 is still queued");
        assert_eq!(a.next(t).unwrap().frame_id, 5);
        assert!(a.drained(0) && !a.drained(1));
    }

    #[test]
    fn a_single_input_delivers_frames_out_of_order_as_they_come() {
        let mut a = aligner(&[false], AlignPolicy::Drop);
        let t = Instant::now();
        for f in [5, 2_000_000, 6] {
            a.push(0, f, f, AGE, t);
        }
        let got: Vec<u64> = std::iter::from_fn(|| a.next(t).map(|s| s.frame_id)).collect();
        assert_eq!(got, vec![5, 2_000_000, 6]);
    }

    #[test]
    fn full_latest_queue_drops_oldest() {
        let mut a: Aligner<u64> = Aligner::new(
            policies(&[true]),
            2,
            Duration::from_secs(1),
            AlignPolicy::Drop,
        );
        let t = Instant::now();
        a.push(0, 1, 1, AGE, t);
        a.push(0, 2, 2, AGE, t);
        assert!(!a.has_room(0));
        a.push(0, 3, 3, AGE, t);
        assert_eq!(a.take_drops()[0].stale, 1);
    }

    /// The stall of issue 12: after a producer restart, one input runs more frames ahead
    /// of its partner than a queue holds. Frames the partner is past are settled at once,
    /// so the sets line up again as soon as the lagging input reaches the other's frames,
    /// without waiting out a timeout per frame.
    #[test]
    fn inputs_a_restart_put_far_apart_realign_without_waiting_for_timeouts() {
        let mut a = aligner(&[false, false], AlignPolicy::Drop);
        let t = Instant::now();
        // Input 0 restarted ahead: frames 100.. fill its queue (8); input 1 is at 90.
        for f in 100..108 {
            a.push(0, f, f, AGE, t);
        }
        assert!(!a.has_room(0));
        let mut delivered = vec![];
        for f in 90..108 {
            // A lossless input takes a frame only when its queue has room (back-pressure).
            assert!(a.has_room(1), "input 1 blocked at frame {f}");
            a.push(1, f, f, AGE, t);
            // No time passes: nothing may wait for the 100 ms timeout.
            while let Some(set) = a.next(t) {
                delivered.push(set.frame_id);
            }
        }
        assert_eq!(delivered, (100..108).collect::<Vec<_>>());
        let drops = a.take_drops();
        assert_eq!(
            drops[1].unmatched, 10,
            "frames 90..100 of input 1 settled at once"
        );
        assert_eq!(drops[0], Drops::default());
        assert!(a.next_deadline().is_none(), "nothing left waiting");
    }

    #[test]
    fn a_lagging_input_with_partial_policy_delivers_what_its_partner_is_past() {
        let mut a = aligner(&[false, false], AlignPolicy::Partial);
        let t = Instant::now();
        a.push(0, 10, 10, AGE, t);
        a.push(1, 12, 12, AGE, t);
        let s = a
            .next(t)
            .expect("input 1 is past frame 10: partial at once");
        assert_eq!(
            (s.frame_id, s.partial, s.items),
            (10, true, vec![Some(10), None])
        );
        assert!(a.next(t).is_none(), "frame 12 may still come on input 0");
    }

    #[test]
    fn a_frame_not_newer_than_its_input_or_a_settled_set_is_stale() {
        let mut a = aligner(&[false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 5, 5, AGE, t);
        a.push(1, 5, 5, AGE, t);
        assert_eq!(a.next(t).unwrap().frame_id, 5);
        a.push(0, 5, 5, AGE, t); // a repeat
        a.push(0, 4, 4, AGE, t); // out of order
        a.push(1, 3, 3, AGE, t); // behind the settled set 5
        let drops = a.take_drops();
        assert_eq!((drops[0].stale, drops[1].stale), (2, 1));
        assert_eq!(a.queued(0) + a.queued(1), 0);
    }

    #[test]
    fn frames_past_their_age_bound_are_expired_on_arrival_and_in_the_queue() {
        let inputs = vec![
            InputPolicy {
                max_age: Some(Duration::from_millis(50)),
                ..InputPolicy::default()
            },
            InputPolicy::default(),
        ];
        let mut a = Aligner::new(inputs, 8, Duration::from_secs(1), AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 1, 1, Duration::from_millis(60), t); // already too old
        a.push(0, 2, 2, Duration::from_millis(20), t); // 30 ms left
        assert_eq!(a.next_deadline(), Some(t + Duration::from_millis(30)));
        assert!(a.next(t + Duration::from_millis(31)).is_none());
        a.push(1, 2, 2, AGE, t + Duration::from_millis(32));
        assert!(
            a.next(t + Duration::from_millis(32)).is_none(),
            "2 expired first"
        );
        let drops = a.take_drops();
        assert_eq!(drops[0].expired, 2);
        assert_eq!(a.queued(1), 1, "input 1 has no age bound; its 2 waits on");
    }
}
