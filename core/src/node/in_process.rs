//! In-process stand-ins for shared memory, for [`crate::testing`]: an input is a queue of
//! frames fed before the node runs, an output a list that captures what it publishes.
//! Frames keep the 64-byte payload alignment of a shared-memory sample, so a typed view
//! works the same on both.

use crate::tensor::{PAYLOAD_ALIGN, TensorHeader};
use std::cell::{Cell, RefCell};
use std::collections::{BTreeMap, VecDeque};
use std::rc::Rc;

/// One cache line, aligned like a shared-memory payload.
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(64))]
struct Block([u8; PAYLOAD_ALIGN]);

/// What a captured payload holds before the node writes it.
const STALE: u8 = 0xff;

/// A payload in memory with a shared-memory payload's alignment.
#[derive(Clone)]
pub(crate) struct AlignedBytes {
    blocks: Vec<Block>,
    len: usize,
}

impl AlignedBytes {
    /// `len` bytes, each `byte`.
    pub(crate) fn filled(len: usize, byte: u8) -> AlignedBytes {
        AlignedBytes {
            blocks: vec![Block([byte; PAYLOAD_ALIGN]); len.div_ceil(PAYLOAD_ALIGN)],
            len,
        }
    }

    pub(crate) fn from_slice(bytes: &[u8]) -> AlignedBytes {
        let mut b = AlignedBytes::filled(bytes.len(), 0);
        b.as_mut_slice().copy_from_slice(bytes);
        b
    }

    pub(crate) fn as_slice(&self) -> &[u8] {
        &bytemuck::cast_slice(&self.blocks)[..self.len]
    }

    pub(crate) fn as_mut_slice(&mut self) -> &mut [u8] {
        &mut bytemuck::cast_slice_mut(&mut self.blocks)[..self.len]
    }
}

/// A tensor message held in memory: what a test feeds, and what an output captures.
#[derive(Clone)]
pub(crate) struct FedFrame {
    pub(crate) header: TensorHeader,
    pub(crate) payload: AlignedBytes,
}

/// The in-process transport of a node under test.
pub(crate) struct InProcess {
    /// Per input name, the frames fed to it (end-of-stream included), taken when the node
    /// opens its inputs.
    pub(crate) feed: RefCell<BTreeMap<String, VecDeque<FedFrame>>>,
    /// Per output name, what the node published on it.
    pub(crate) captures: RefCell<BTreeMap<String, Rc<Capture>>>,
}

/// What one output published.
#[derive(Default)]
pub(crate) struct Capture {
    pub(crate) frames: RefCell<Vec<FedFrame>>,
    pub(crate) ended: Cell<bool>,
}

impl Capture {
    /// A buffer for a payload of `bytes`, as a loaned sample is. It starts as all ones bits
    /// (NaN as floats), not zeros: like a loaned sample's stale bytes, what the node leaves
    /// unwritten must show.
    pub(crate) fn loan(bytes: usize) -> AlignedBytes {
        AlignedBytes::filled(bytes, STALE)
    }

    /// Keep a written payload under its header, stamped after the fill as a shared-memory
    /// send stamps it.
    pub(crate) fn keep(&self, header: TensorHeader, payload: AlignedBytes) {
        self.frames.borrow_mut().push(FedFrame { header, payload });
    }
}
