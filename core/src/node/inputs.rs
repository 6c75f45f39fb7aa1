//! A node's inputs: frames taken from shared memory (or from a test's feed), checked
//! against their producer's declaration, counted, and aligned by frame id.

use super::accounting::{Accounting, STATS_INTERVAL};
use super::consumer::{Edge, SharedInputs};
use super::context::{NodeContext, Transport};
use super::in_process::FedFrame;
use super::input_set::{InputSet, Payload, Received};
use super::meta::FrameMeta;
use super::outputs::check_shape;
use super::stop::stop_requested;
use crate::align::{Aligned, Aligner, InputPolicy};
use crate::counters::InputCount;
use crate::error::{Error, Result};
use crate::graph::{InputTable, OutputSpec, Overflow, split_port};
use crate::tensor::{TensorHeader, flags, now_ns};
use std::collections::VecDeque;
use std::rc::Rc;
use std::time::{Duration, Instant};

/// What [`Inputs::next_event`] returns.
pub enum InputEvent {
    /// The next aligned input set.
    Set(InputSet),
    /// This input sent end-of-stream, and every frame it sent before has been returned in a
    /// set (or dropped by alignment).
    Ended(String),
}

/// One connected input: its settings, its producer's declaration and what it has seen.
pub(super) struct InputPort {
    name: String,
    table: InputTable,
    upstream: OutputSpec,
    /// This input's block in the node's counters.
    pub(super) counter: usize,
    /// (epoch, seq) of the last sample, to count samples lost in the ring.
    last: Option<(u32, u64)>,
    rejected_logged: bool,
}

/// Where the inputs' frames come from.
enum Link {
    Shared(SharedInputs),
    /// Per port, the frames a test fed, in order.
    Fed(Vec<VecDeque<FedFrame>>),
}

/// A node's inputs. [`recv`](Inputs::recv) returns the next aligned set.
pub struct Inputs {
    ports: Vec<InputPort>,
    link: Link,
    aligner: Aligner<Received>,
    /// Per port: [`InputEvent::Ended`] has been returned for it.
    ended_reported: Vec<bool>,
    accounting: Rc<Accounting>,
    sink: bool,
    /// This process is the node's first incarnation (epoch 0).
    first_run: bool,
}

impl Inputs {
    /// The connected inputs of `ctx`'s node; aligned by frame id unless `unaligned`.
    pub(super) fn open(ctx: &NodeContext, unaligned: bool) -> Result<Inputs> {
        let spec = ctx.spec();
        let mut ports = vec![];
        let mut edges = vec![];
        for (counter, (name, input)) in spec.inputs.iter().enumerate() {
            let table = &input.0;
            let Some((src, out)) = table.from.as_ref().and_then(|f| split_port(f)) else {
                continue;
            };
            let upstream = ctx
                .graph
                .output(src, out)
                .cloned()
                .ok_or_else(|| Error::Port(format!("{src}/{out} is not declared")))?;
            edges.push(Edge {
                name,
                table,
                producer: src,
                output: out,
            });
            ports.push(InputPort {
                name: name.clone(),
                table: table.clone(),
                upstream,
                counter,
                last: None,
                rejected_logged: false,
            });
        }
        if ports.is_empty() {
            return Err(Error::Port(format!(
                "node {:?} has no connected inputs",
                ctx.id()
            )));
        }
        let link = match &ctx.transport {
            Transport::Shared(iox) => Link::Shared(SharedInputs::open(
                iox,
                &ctx.graph,
                ctx.id(),
                &edges,
                spec.wake,
            )?),
            Transport::InProcess(p) => {
                let mut feed = p.feed.borrow_mut();
                Link::Fed(
                    ports
                        .iter()
                        .map(|port| feed.remove(&port.name).unwrap_or_default())
                        .collect(),
                )
            }
        };
        let align = spec.align();
        let policies = ports
            .iter()
            .map(|p| InputPolicy {
                latest: p.table.overflow == Overflow::Latest,
                required: ctx
                    .contract
                    .inputs
                    .iter()
                    .any(|c| c.name == p.name && c.required),
                max_age: p.table.max_age_ms.map(Duration::from_millis),
            })
            .collect();
        // Keep one borrowed sample in reserve for the set being processed.
        let capacity = ports.iter().map(|p| p.table.queue).max().unwrap_or(1) + 1;
        let aligner = if unaligned {
            Aligner::unaligned(ports.len(), capacity)
        } else {
            Aligner::new(
                policies,
                capacity,
                Duration::from_millis(align.timeout_ms),
                align.policy,
            )
        };
        Ok(Inputs {
            aligner,
            ended_reported: vec![false; ports.len()],
            ports,
            link,
            accounting: ctx.accounting.clone(),
            sink: spec.outputs.is_empty(),
            first_run: ctx.epoch == 0,
        })
    }

    /// Never be woken by a producer: look for new data every `period` instead. For
    /// observers such as bridges and monitors: on a machine with few cores, one more process
    /// waking for every frame delays the graph's own consumers; a polled one does not
    /// compete at frame time, at the price of up to `period` of latency of its own.
    pub fn polled(mut self, period: Duration) -> Inputs {
        if let Link::Shared(s) = &mut self.link {
            s.poll = Some(period);
        }
        self
    }

    /// The next input set, or `None` when every input has ended or the node is stopping.
    pub fn recv(&mut self) -> Result<Option<InputSet>> {
        loop {
            match self.next_event()? {
                Some(InputEvent::Set(set)) => return Ok(Some(set)),
                Some(InputEvent::Ended(_)) => continue,
                None => return Ok(None),
            }
        }
    }

    /// [`recv`](Self::recv), and also each input's end the moment it is reached, for nodes
    /// that pass ends on per input (a bridge: one port's remote consumers finish while the
    /// others run on). `None` when every input has ended or the node is stopping.
    pub fn next_event(&mut self) -> Result<Option<InputEvent>> {
        loop {
            if stop_requested() {
                return Ok(None);
            }
            self.drain()?;
            let set = self.aligner.next(Instant::now());
            self.accounting
                .add_drops(&self.aligner.take_drops(), &self.ports);
            if let Some(set) = set {
                return Ok(Some(InputEvent::Set(self.deliver(set))));
            }
            if let Some(i) =
                (0..self.ports.len()).find(|&i| !self.ended_reported[i] && self.aligner.drained(i))
            {
                self.ended_reported[i] = true;
                return Ok(Some(InputEvent::Ended(self.ports[i].name.clone())));
            }
            if self.aligner.finished() {
                return Ok(None);
            }
            self.accounting.maybe_publish();
            self.wait()?;
        }
    }

    fn deliver(&mut self, set: Aligned<Received>) -> InputSet {
        let mut meta = FrameMeta {
            frame_id: set.frame_id,
            acq_time_ns: u64::MAX,
            flags: if set.partial {
                flags::PARTIAL_INPUTS
            } else {
                0
            },
        };
        for r in set.items.iter().flatten() {
            let h = r.header();
            meta.acq_time_ns = meta.acq_time_ns.min(h.acq_time_ns);
            meta.flags |= h.flags & !flags::END_OF_STREAM;
        }
        if meta.acq_time_ns == u64::MAX {
            meta.acq_time_ns = 0;
        }
        self.accounting.stats.borrow_mut().frames_in += 1;
        let now = now_ns();
        let counters = &self.accounting.counters;
        for (port, item) in self.ports.iter().zip(&set.items) {
            if let Some(r) = item {
                counters.add_input(port.counter, InputCount::Delivered, 1);
                // Publication to delivery: the edge's transport, queueing and alignment.
                let published = r.header().pub_time_ns;
                if published > 0 {
                    counters.add_latency(port.counter, now.saturating_sub(published));
                }
            }
        }
        if self.sink {
            // A sink's latency is acquisition to receipt.
            let latency = (meta.acq_time_ns > 0).then(|| now.saturating_sub(meta.acq_time_ns));
            self.accounting.record_frame(latency);
        }
        InputSet {
            names: self.ports.iter().map(|p| p.name.clone()).collect(),
            items: set.items,
            meta,
        }
    }

    /// Move what the subscribers (or the feed) hold into the aligner.
    fn drain(&mut self) -> Result<()> {
        let now = Instant::now();
        let now_ns = now_ns();
        for i in 0..self.ports.len() {
            let lossless = self.ports[i].table.overflow == Overflow::Block;
            // A lossless input leaves samples in iceoryx2's queue (back-pressure) when full.
            while !lossless || self.aligner.has_room(i) {
                let payload = match &mut self.link {
                    Link::Shared(s) => s.receive(i)?.map(Payload::Shared),
                    Link::Fed(queues) => queues[i].pop_front().map(Payload::Fed),
                };
                let Some(payload) = payload else { break };
                self.take(i, payload, now, now_ns);
            }
        }
        Ok(())
    }

    /// Count, check and queue one message of input `i`.
    fn take(&mut self, i: usize, payload: Payload, now: Instant, now_ns: u64) {
        let port = &mut self.ports[i];
        let h = *payload.header();
        let lost = samples_lost(port.last, self.first_run, &h);
        self.accounting.stats.borrow_mut().dropped_overflow += lost;
        let counters = &self.accounting.counters;
        counters.add_input(port.counter, InputCount::Overflow, lost);
        port.last = Some((h.epoch, h.seq));
        if h.is_end_of_stream() {
            self.aligner.end(i);
            if let Link::Shared(s) = &self.link {
                s.acknowledge_end(i);
            }
            return;
        }
        counters.add_input(port.counter, InputCount::Received, 1);
        match validate(&port.upstream, &h, payload.bytes().len()) {
            Ok(bytes) => {
                let age = match h.acq_time_ns {
                    0 => Duration::ZERO, // no acquisition time, no age
                    t => Duration::from_nanos(now_ns.saturating_sub(t)),
                };
                let item = Received { payload, bytes };
                self.aligner.push(i, h.frame_id, item, age, now);
            }
            Err(why) => {
                counters.add_input(port.counter, InputCount::Malformed, 1);
                self.accounting.stats.borrow_mut().dropped_malformed += 1;
                if !port.rejected_logged {
                    port.rejected_logged = true;
                    tracing::error!(
                        "input {:?}: malformed tensor rejected (counted as dropped): {why}",
                        port.name
                    );
                }
            }
        }
    }

    fn wait(&mut self) -> Result<()> {
        let deadline = self
            .aligner
            .next_deadline()
            .map(|d| d.saturating_duration_since(Instant::now()));
        match &mut self.link {
            Link::Shared(s) => s.wait(deadline.unwrap_or(STATS_INTERVAL).min(STATS_INTERVAL)),
            Link::Fed(queues) => {
                // Nothing more will arrive: only alignment's clock can still move.
                if let Some(wait) = deadline {
                    std::thread::sleep(wait);
                    return Ok(());
                }
                let open: Vec<&str> = self
                    .ports
                    .iter()
                    .zip(queues.iter())
                    .enumerate()
                    .filter(|(i, (_, q))| q.is_empty() && !self.aligner.drained(*i))
                    .map(|(_, (p, _))| p.name.as_str())
                    .collect();
                Err(Error::configuration(format!(
                    "in-process inputs {} ran out of fed frames without end-of-stream, so a \
                     real run would wait here forever: feed their end (NodeTest::end)",
                    open.join(", ")
                )))
            }
        }
    }
}

/// Samples of one input lost in the ring before `h` arrived, from the gap in its
/// producer's sequence numbers since the `last` (epoch, seq) seen.
fn samples_lost(last: Option<(u32, u64)>, first_run: bool, h: &TensorHeader) -> u64 {
    match last {
        Some((epoch, seq)) if epoch == h.epoch => h.seq.saturating_sub(seq + 1),
        // Producers wait for their graph consumers before the first frame, so when both
        // sides are on their first run, samples before the first one received were lost
        // in the ring, not sent before we subscribed.
        None if first_run && h.epoch == 0 => h.seq,
        // A restarted producer numbers from 0 again; a restarted consumer cannot know
        // what it missed while it was down.
        _ => 0,
    }
}

/// Tensor size in bytes if the header is well formed, matches the upstream declaration and
/// fits the `payload` bytes that came with it.
fn validate(
    upstream: &OutputSpec,
    h: &TensorHeader,
    payload: usize,
) -> std::result::Result<usize, String> {
    if h.version != crate::tensor::HEADER_VERSION {
        return Err(format!(
            "header version {} (expected {})",
            h.version,
            crate::tensor::HEADER_VERSION
        ));
    }
    if h.dtype() != Some(upstream.dtype) {
        return Err(format!(
            "dtype code {} (declared {})",
            h.dtype, upstream.dtype
        ));
    }
    check_shape("upstream", upstream, h.shape()).map_err(|e| e.to_string())?;
    let bytes = h.payload_bytes().ok_or("payload size overflows")?;
    if payload < bytes {
        return Err(format!("payload {payload} bytes, header says {bytes}"));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Dim;
    use crate::tensor::DType;

    fn header(epoch: u32, seq: u64) -> TensorHeader {
        TensorHeader {
            epoch,
            seq,
            ..TensorHeader::new(DType::F32, &[2]).unwrap()
        }
    }

    #[test]
    fn a_gap_in_sequence_numbers_counts_the_samples_lost_between() {
        assert_eq!(samples_lost(Some((0, 4)), true, &header(0, 5)), 0);
        assert_eq!(samples_lost(Some((0, 4)), true, &header(0, 8)), 3);
        // A repeated or older number is not a negative loss.
        assert_eq!(samples_lost(Some((0, 4)), true, &header(0, 4)), 0);
        assert_eq!(samples_lost(Some((0, 4)), true, &header(0, 2)), 0);
    }

    #[test]
    fn the_first_sample_counts_what_the_ring_lost_only_when_both_sides_start_fresh() {
        assert_eq!(samples_lost(None, true, &header(0, 0)), 0);
        assert_eq!(samples_lost(None, true, &header(0, 3)), 3);
        // A restarted consumer, or a restarted producer, subscribed late or renumbered.
        assert_eq!(samples_lost(None, false, &header(0, 3)), 0);
        assert_eq!(samples_lost(None, true, &header(1, 3)), 0);
        // A producer's new epoch starts its numbers again.
        assert_eq!(samples_lost(Some((0, 90)), true, &header(1, 2)), 0);
    }

    #[test]
    fn a_message_is_checked_against_its_producers_declaration() {
        let upstream = OutputSpec {
            dtype: DType::F32,
            shape: vec![Dim::Symbol("N".into())],
            max_bytes: Some(64),
        };
        assert_eq!(validate(&upstream, &header(0, 0), 8), Ok(8));
        let short = validate(&upstream, &header(0, 0), 4).unwrap_err();
        assert_eq!(short, "payload 4 bytes, header says 8");
        let mut wrong = header(0, 0);
        wrong.dtype = DType::U8 as u8;
        assert!(
            validate(&upstream, &wrong, 8)
                .unwrap_err()
                .contains("dtype")
        );
        let big = TensorHeader::new(DType::F32, &[32]).unwrap();
        assert!(
            validate(&upstream, &big, 128)
                .unwrap_err()
                .contains("does not fit")
        );
    }
}
