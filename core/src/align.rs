//! Aligning a node's inputs by frame id (like ROS message_filters' exact-time policy).
//!
//! Each input queues what it received. A frame id present on every input makes a complete
//! set. Lossless inputs take the oldest complete set; if any input is latest-only, the
//! newest complete set wins and older ones are dropped as stale. Frames whose partners do
//! not arrive within the timeout (or whose partner input has ended) are dropped or, with
//! the `partial` policy, delivered without them. Every discarded frame is counted.

use crate::graph::AlignPolicy;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

struct Pending<T> {
    frame_id: u64,
    arrived: Instant,
    item: T,
}

/// Frames discarded by one call, by reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Drops {
    /// A newer frame was available on a latest-only input.
    pub stale: u64,
    /// Partner frames never arrived.
    pub unmatched: u64,
}

impl std::ops::AddAssign for Drops {
    fn add_assign(&mut self, o: Drops) {
        self.stale += o.stale;
        self.unmatched += o.unmatched;
    }
}

/// One aligned set: an entry per input, `None` only in partial sets.
#[derive(Debug)]
pub struct Aligned<T> {
    pub frame_id: u64,
    pub items: Vec<Option<T>>,
    pub partial: bool,
}

pub struct Aligner<T> {
    queues: Vec<VecDeque<Pending<T>>>,
    latest: Vec<bool>,
    ended: Vec<bool>,
    /// Inputs a partial set cannot go without.
    required: Vec<bool>,
    capacity: usize,
    timeout: Duration,
    policy: AlignPolicy,
    /// Deliver every frame on its own, in arrival order, without waiting for partners.
    unaligned: bool,
}

impl<T> Aligner<T> {
    /// `latest[i]` says whether input `i` is latest-only; `capacity` bounds each queue
    /// (iceoryx2 limits how many samples a subscriber may hold).
    pub fn new(latest: Vec<bool>, capacity: usize, timeout: Duration, policy: AlignPolicy) -> Self {
        let n = latest.len();
        Aligner {
            queues: (0..n).map(|_| VecDeque::new()).collect(),
            latest,
            ended: vec![false; n],
            required: vec![false; n],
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
                vec![false; inputs],
                capacity,
                Duration::ZERO,
                AlignPolicy::Partial,
            )
        }
    }

    /// Under the `partial` policy, a set missing any input marked here is discarded (and
    /// counted) instead of delivered: a node can do without an optional partner, never
    /// without its main input.
    pub fn with_required(mut self, required: Vec<bool>) -> Self {
        assert_eq!(required.len(), self.queues.len());
        self.required = required;
        self
    }

    /// Whether input `port` may take another frame without dropping one.
    pub fn has_room(&self, port: usize) -> bool {
        self.queues[port].len() < self.capacity
    }

    /// Queue a frame; a full latest-only queue drops its oldest frame.
    pub fn push(&mut self, port: usize, frame_id: u64, item: T, now: Instant) -> Drops {
        let mut drops = Drops::default();
        let q = &mut self.queues[port];
        while q.len() >= self.capacity {
            q.pop_front();
            drops.stale += 1;
        }
        q.push_back(Pending {
            frame_id,
            arrived: now,
            item,
        });
        drops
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

    /// When the oldest incomplete frame times out, if any frame is queued.
    pub fn next_deadline(&self) -> Option<Instant> {
        self.queues
            .iter()
            .filter_map(|q| q.front().map(|p| p.arrived + self.timeout))
            .min()
    }

    /// The next set to deliver, if one is ready, and what was discarded on the way.
    pub fn next(&mut self, now: Instant) -> (Option<Aligned<T>>, Drops) {
        let mut drops = Drops::default();
        if self.unaligned {
            return (self.take_oldest(), drops);
        }
        loop {
            if let Some(set) = self.take_complete(&mut drops) {
                return (Some(set), drops);
            }
            // The oldest queued frame that can no longer be completed.
            let Some(oldest) = self.oldest_expired(now) else {
                return (None, drops);
            };
            let set = self.take(oldest, true);
            let usable = self.policy == AlignPolicy::Partial
                && set
                    .items
                    .iter()
                    .zip(&self.required)
                    .all(|(item, required)| item.is_some() || !required);
            if usable {
                return (Some(set), drops);
            }
            drops.unmatched += set.items.iter().flatten().count() as u64;
        }
    }

    fn take_complete(&mut self, drops: &mut Drops) -> Option<Aligned<T>> {
        let (first, rest) = self.queues.split_first()?;
        let complete = first
            .iter()
            .map(|p| p.frame_id)
            .filter(|f| rest.iter().all(|q| q.iter().any(|p| p.frame_id == *f)));
        let latest_any = self.latest.iter().any(|l| *l);
        let chosen = if latest_any {
            complete.max()?
        } else {
            complete.min()?
        };
        for q in &mut self.queues {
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

    fn oldest_expired(&self, now: Instant) -> Option<u64> {
        // A frame can no longer complete once a partner input that lacks it has ended.
        let orphaned = |i: usize, f: u64| {
            self.queues
                .iter()
                .enumerate()
                .any(|(j, q)| j != i && self.ended[j] && !q.iter().any(|p| p.frame_id == f))
        };
        self.queues
            .iter()
            .enumerate()
            .filter_map(|(i, q)| q.front().map(|p| (i, p)))
            .filter(|(i, p)| {
                now.duration_since(p.arrived) >= self.timeout || orphaned(*i, p.frame_id)
            })
            .min_by_key(|(_, p)| p.arrived)
            .map(|(_, p)| p.frame_id)
    }

    fn take(&mut self, frame_id: u64, partial: bool) -> Aligned<T> {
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

    fn aligner(latest: Vec<bool>, policy: AlignPolicy) -> Aligner<u64> {
        Aligner::new(latest, 8, Duration::from_millis(100), policy)
    }

    #[test]
    fn unaligned_delivers_every_frame_alone_in_arrival_order() {
        let mut a = Aligner::unaligned(2, 8);
        let t = Instant::now();
        a.push(0, 7, 70, t);
        a.push(1, 3, 30, t + Duration::from_millis(1));
        a.push(0, 8, 80, t + Duration::from_millis(2));
        let mut got = vec![];
        while let (Some(set), drops) = a.next(t) {
            assert_eq!(drops, Drops::default());
            assert_eq!(set.items.iter().flatten().count(), 1);
            got.push((
                set.frame_id,
                set.items.into_iter().flatten().next().unwrap(),
            ));
        }
        assert_eq!(got, vec![(7, 70), (3, 30), (8, 80)]);
    }

    #[test]
    fn single_lossless_input_is_fifo() {
        let mut a = aligner(vec![false], AlignPolicy::Drop);
        let t = Instant::now();
        for f in 0..3 {
            a.push(0, f, f, t);
        }
        let got: Vec<u64> = (0..3).map(|_| a.next(t).0.unwrap().frame_id).collect();
        assert_eq!(got, vec![0, 1, 2]);
        assert!(a.next(t).0.is_none());
    }

    #[test]
    fn single_latest_input_takes_newest_and_counts_stale() {
        let mut a = aligner(vec![true], AlignPolicy::Drop);
        let t = Instant::now();
        for f in 0..5 {
            a.push(0, f, f, t);
        }
        let (set, drops) = a.next(t);
        assert_eq!(set.unwrap().frame_id, 4);
        assert_eq!(drops.stale, 4);
    }

    #[test]
    fn two_inputs_pair_by_frame_id_out_of_order() {
        let mut a = aligner(vec![false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 1, 10, t);
        a.push(0, 2, 20, t);
        assert!(a.next(t).0.is_none());
        a.push(1, 2, 21, t);
        a.push(1, 1, 11, t);
        let s = a.next(t).0.unwrap();
        assert_eq!((s.frame_id, s.items), (1, vec![Some(10), Some(11)]));
        let s = a.next(t).0.unwrap();
        assert_eq!((s.frame_id, s.items), (2, vec![Some(20), Some(21)]));
    }

    #[test]
    fn missing_partner_is_dropped_after_timeout() {
        let mut a = aligner(vec![false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 7, 70, t);
        assert!(a.next(t + Duration::from_millis(50)).0.is_none());
        let (set, drops) = a.next(t + Duration::from_millis(150));
        assert!(set.is_none());
        assert_eq!(drops.unmatched, 1);
        assert!(a.next_deadline().is_none());
    }

    #[test]
    fn a_partial_set_without_a_required_input_is_discarded_and_counted() {
        let mut a =
            aligner(vec![false, false], AlignPolicy::Partial).with_required(vec![true, false]);
        let t = Instant::now();
        a.push(1, 7, 70, t);
        a.push(0, 8, 80, t + Duration::from_millis(10));
        let later = t + Duration::from_millis(150);
        let (set, drops) = a.next(later);
        let set = set.expect("frame 8 without its optional partner");
        assert_eq!((set.frame_id, set.partial), (8, true));
        assert_eq!(drops.unmatched, 1, "frame 7 had only the optional input");
    }

    #[test]
    fn missing_partner_is_delivered_partial_when_asked() {
        let mut a = aligner(vec![false, false], AlignPolicy::Partial);
        let t = Instant::now();
        a.push(1, 7, 71, t);
        let s = a.next(t + Duration::from_millis(150)).0.unwrap();
        assert!(s.partial);
        assert_eq!(s.items, vec![None, Some(71)]);
    }

    #[test]
    fn a_skipped_frame_is_counted_when_a_later_one_completes() {
        let mut a = aligner(vec![false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 1, 1, t);
        a.push(0, 2, 2, t);
        a.push(1, 2, 2, t);
        let (s, drops) = a.next(t);
        assert_eq!(s.unwrap().frame_id, 2);
        assert_eq!(drops.unmatched, 1);
    }

    #[test]
    fn ended_partner_releases_waiting_frames() {
        let mut a = aligner(vec![false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 3, 3, t);
        a.end(1);
        let (s, drops) = a.next(t);
        assert!(s.is_none());
        assert_eq!(drops.unmatched, 1);
        a.end(0);
        assert!(a.finished());
    }

    #[test]
    fn an_ended_input_does_not_release_frames_its_partner_may_still_deliver() {
        let mut a = aligner(vec![false, false], AlignPolicy::Drop);
        let t = Instant::now();
        a.push(0, 5, 5, t);
        a.end(0);
        // Input 1 has not ended: frame 5 may still arrive on it.
        let (set, drops) = a.next(t);
        assert!(set.is_none());
        assert_eq!(drops, Drops::default());
        a.push(1, 5, 5, t);
        assert!(!a.drained(0), "frame 5 of input 0 is still queued");
        assert_eq!(a.next(t).0.unwrap().frame_id, 5);
        assert!(a.drained(0) && !a.drained(1));
    }

    #[test]
    fn full_latest_queue_drops_oldest() {
        let mut a: Aligner<u64> =
            Aligner::new(vec![true], 2, Duration::from_secs(1), AlignPolicy::Drop);
        let t = Instant::now();
        assert_eq!(a.push(0, 1, 1, t).stale, 0);
        assert_eq!(a.push(0, 2, 2, t).stale, 0);
        assert!(!a.has_room(0));
        assert_eq!(a.push(0, 3, 3, t).stale, 1);
    }
}
