//! A node's outputs: a frame's header and payload, checked against the output's
//! declaration, published in place (in shared memory, or captured by a test), and counted.

use super::accounting::Accounting;
use super::context::{NodeContext, Transport};
use super::in_process::{AlignedBytes, Capture};
use super::meta::FrameMeta;
use super::producer::{SharedOutput, SharedSample};
use crate::counters::OutputCount;
use crate::error::{Error, Result};
use crate::graph::OutputSpec;
use crate::graph::spec::shape_to_string;
use crate::shape::{Symbolic, fit};
use crate::tensor::{DType, Element, TensorHeader, flags, now_ns};
use std::cell::Cell;
use std::rc::Rc;

/// Where an output's frames go.
enum Link {
    /// Boxed once when the output opens: the iceoryx2 ports are large.
    Shared(Box<SharedOutput>),
    Captured(Rc<Capture>),
}

pub(super) struct OutputInner {
    /// The producing node: this one, or a remote one a link republishes.
    node: String,
    name: String,
    spec: OutputSpec,
    link: Link,
    epoch: u32,
    /// This output's place in the accounting's per-output frame counts.
    index: usize,
    /// This output's block in the node's counters.
    counter: Option<usize>,
    seq: Cell<u64>,
    finished: Cell<bool>,
    accounting: Rc<Accounting>,
}

/// A node output: publishes tensors written in place in shared memory.
#[derive(Clone)]
pub struct Output {
    inner: Rc<OutputInner>,
}

impl Output {
    /// Output `name` of `node` (this one, or a remote one a link republishes), declared
    /// `spec`; opened once per context, later calls share it.
    pub(super) fn open(
        ctx: &NodeContext,
        node: String,
        name: &str,
        spec: OutputSpec,
    ) -> Result<Output> {
        if let Some(existing) = ctx
            .outputs
            .borrow()
            .iter()
            .find(|o| o.node == node && o.name == name)
        {
            return Ok(Output {
                inner: existing.clone(),
            });
        }
        // This node's own outputs are accounted for in its counters (a link's republished
        // remote outputs are the remote producer's).
        let counter = (node == ctx.id())
            .then(|| ctx.spec().outputs.keys().position(|k| k == name))
            .flatten();
        let link = match &ctx.transport {
            Transport::Shared(iox) => Link::Shared(Box::new(SharedOutput::open(
                iox,
                &ctx.graph,
                &node,
                name,
                counter,
                &ctx.accounting,
            )?)),
            Transport::InProcess(p) => Link::Captured(
                p.captures
                    .borrow_mut()
                    .entry(name.to_string())
                    .or_default()
                    .clone(),
            ),
        };
        let index = {
            let mut counts = ctx.accounting.out_counts.borrow_mut();
            counts.push(0);
            counts.len() - 1
        };
        let inner = Rc::new(OutputInner {
            node,
            name: name.into(),
            spec,
            link,
            epoch: ctx.epoch,
            index,
            counter,
            seq: Cell::new(0),
            finished: Cell::new(false),
            accounting: ctx.accounting.clone(),
        });
        ctx.outputs.borrow_mut().push(inner.clone());
        Ok(Output { inner })
    }

    /// End-of-stream on every output `ctx` opened.
    pub(super) fn finish_all(ctx: &NodeContext) {
        for o in ctx.outputs.borrow().iter() {
            let output = Output { inner: o.clone() };
            if let Err(e) = output.finish() {
                tracing::warn!("cannot send end-of-stream on {:?}: {e}", o.name);
            }
        }
    }

    /// The output's name in the graph.
    pub fn name(&self) -> &str {
        &self.inner.name
    }

    /// The output's declaration: dtype, shape and size limit.
    pub fn spec(&self) -> &OutputSpec {
        &self.inner.spec
    }

    /// Loan a shared-memory sample, let `fill` write the payload in place, and send it.
    /// The buffer holds stale bytes from earlier frames: `fill` must write all of it.
    pub fn publish(
        &self,
        meta: FrameMeta,
        shape: &[u64],
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<()> {
        let mut loan = self.loan(meta, shape)?;
        fill(loan.payload_mut());
        loan.send()
    }

    /// Loan a sample for a tensor of `shape` of frame `meta`, to be written in place and
    /// sent with [`Loan::send`]: [`publish`](Self::publish) for a caller that cannot hand
    /// over a closure (a Python node filling a numpy view). It holds stale bytes from
    /// earlier frames; dropped unsent, it is returned and nothing is published.
    pub fn loan(&self, meta: FrameMeta, shape: &[u64]) -> Result<Loan> {
        let o = &*self.inner;
        let bytes = check_shape(&o.name, &o.spec, shape)?;
        if o.finished.get() {
            return Err(Error::Port(format!(
                "output {:?} already sent end-of-stream",
                o.name
            )));
        }
        let mut header = TensorHeader::new(o.spec.dtype, shape)
            .ok_or_else(|| Error::Port(format!("output {:?}: rank above the maximum", o.name)))?;
        header.frame_id = meta.frame_id;
        header.acq_time_ns = meta.acq_time_ns;
        header.flags = meta.flags;
        let buffer = match &o.link {
            Link::Shared(port) => {
                port.wait_for_consumers(&o.name, &o.accounting)?;
                Buffer::Shared(port.loan(&o.name, bytes)?)
            }
            Link::Captured(_) => Buffer::Captured(Capture::loan(bytes)),
        };
        Ok(Loan {
            output: self.clone(),
            meta,
            header,
            bytes,
            buffer,
        })
    }

    /// [`publish`](Self::publish) with the payload viewed as elements of `T`.
    pub fn publish_typed<T: Element>(
        &self,
        meta: FrameMeta,
        shape: &[u64],
        fill: impl FnOnce(&mut [T]),
    ) -> Result<()> {
        self.check_dtype(T::DTYPE)?;
        self.publish(meta, shape, |buf| fill(bytemuck::cast_slice_mut(buf)))
    }

    /// Publish a copy of `data`.
    pub fn publish_slice<T: Element>(
        &self,
        meta: FrameMeta,
        shape: &[u64],
        data: &[T],
    ) -> Result<()> {
        self.check_dtype(T::DTYPE)?;
        let src: &[u8] = bytemuck::cast_slice(data);
        let expected = check_shape(&self.inner.name, &self.inner.spec, shape)?;
        if src.len() != expected {
            return Err(Error::Port(format!(
                "output {:?}: {} bytes given for shape {shape:?} ({expected} bytes)",
                self.inner.name,
                src.len()
            )));
        }
        self.publish(meta, shape, |buf| buf.copy_from_slice(src))
    }

    /// Send end-of-stream: consumers finish once all their inputs have ended.
    pub fn finish(&self) -> Result<()> {
        let o = &*self.inner;
        if o.finished.replace(true) {
            return Ok(());
        }
        let mut header = TensorHeader::new(o.spec.dtype, &[0]).expect("rank 1");
        header.flags = flags::END_OF_STREAM;
        match &o.link {
            Link::Shared(port) => port.finish(&o.name, || o.stamp(header))?,
            Link::Captured(capture) => capture.ended.set(true),
        }
        Ok(())
    }

    fn check_dtype(&self, d: DType) -> Result<()> {
        if d != self.inner.spec.dtype {
            return Err(Error::Port(format!(
                "output {:?} is declared {} but the node wrote {d}",
                self.inner.name, self.inner.spec.dtype
            )));
        }
        Ok(())
    }
}

impl OutputInner {
    /// Count a frame sent on this output.
    fn sent(&self, meta: FrameMeta) {
        self.accounting.out_counts.borrow_mut()[self.index] += 1;
        if let Some(c) = self.counter {
            let counters = &self.accounting.counters;
            counters.add_output(c, OutputCount::Published, 1);
            counters.set_output(c, OutputCount::NextFrameId, meta.frame_id + 1);
            counters.set_output(c, OutputCount::LastAcqNs, meta.acq_time_ns);
        }
        let latency = (meta.acq_time_ns > 0).then(|| now_ns().saturating_sub(meta.acq_time_ns));
        self.accounting.record_frame(latency);
        self.accounting.maybe_publish();
    }

    /// `header` as sent: numbered in this output's sequence, with the producer's epoch and
    /// the publication time.
    fn stamp(&self, mut header: TensorHeader) -> TensorHeader {
        header.seq = self.seq.replace(self.seq.get() + 1);
        header.epoch = self.epoch;
        header.pub_time_ns = now_ns();
        header
    }
}

/// Where a loan's payload is written.
enum Buffer {
    Shared(SharedSample),
    Captured(AlignedBytes),
}

/// A tensor's payload loaned from an [`Output`], written in place, then sent
/// ([`Output::loan`]).
pub struct Loan {
    output: Output,
    meta: FrameMeta,
    header: TensorHeader,
    /// The tensor's size; the sample may be longer.
    bytes: usize,
    buffer: Buffer,
}

impl Loan {
    /// The header the tensor will be sent under (its sequence number and publication time
    /// are stamped at [`send`](Self::send)).
    pub fn header(&self) -> &TensorHeader {
        &self.header
    }

    /// The payload, to be written in full: it holds stale bytes from earlier frames. Its
    /// address stays the same until the loan is sent or dropped.
    pub fn payload_mut(&mut self) -> &mut [u8] {
        match &mut self.buffer {
            Buffer::Shared(sample) => &mut sample.payload_mut()[..self.bytes],
            Buffer::Captured(payload) => payload.as_mut_slice(),
        }
    }

    /// [`payload_mut`](Self::payload_mut) as elements of `T`, which must be the output's dtype.
    pub fn as_mut_slice<T: Element>(&mut self) -> Result<&mut [T]> {
        self.output.check_dtype(T::DTYPE)?;
        Ok(bytemuck::cast_slice_mut(self.payload_mut()))
    }

    /// Send the tensor to the output's consumers.
    pub fn send(self) -> Result<()> {
        let o = &*self.output.inner;
        let header = o.stamp(self.header);
        match (&o.link, self.buffer) {
            (Link::Shared(port), Buffer::Shared(sample)) => {
                port.send(&o.name, sample, || header)?
            }
            (Link::Captured(capture), Buffer::Captured(payload)) => capture.keep(header, payload),
            _ => unreachable!("a loan's buffer comes from its output's link"),
        }
        o.sent(self.meta);
        Ok(())
    }
}

/// Payload bytes of `shape` if it fits the declared output, else an error naming both.
pub(super) fn check_shape(name: &str, spec: &OutputSpec, shape: &[u64]) -> Result<usize> {
    let fits = fit(&spec.shape, shape, None, Symbolic::Refused).is_ok();
    let bytes = spec.dtype.payload_bytes(shape).ok();
    match (fits, bytes) {
        (true, Some(b)) if spec.max_bytes.is_none_or(|m| b <= m) => Ok(b),
        _ => Err(Error::Port(format!(
            "output {name:?}: shape {shape:?} does not fit the declared {}{} (max_bytes {:?})",
            spec.dtype,
            shape_to_string(&spec.shape),
            spec.max_bytes
        ))),
    }
}
