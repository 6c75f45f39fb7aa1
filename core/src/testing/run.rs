//! What a node did in a [`NodeTest::run`](super::NodeTest::run): the frames each output
//! published, whether it ended, and the node's statistics.

use super::misuse;
use crate::error::Result;
use crate::node::{Capture, FedFrame, FrameMeta};
use crate::stats::NodeStats;
use crate::tensor::{Element, TensorHeader};
use std::collections::BTreeMap;

/// What a node did in a [`NodeTest::run`].
pub struct Run {
    pub(super) outputs: BTreeMap<String, Published>,
    pub(super) stats: NodeStats,
}

/// What one output published, and whether it ended.
pub(super) struct Published {
    frames: Vec<Frame>,
    ended: bool,
}

impl From<Option<&Capture>> for Published {
    fn from(c: Option<&Capture>) -> Published {
        match c {
            Some(c) => Published {
                frames: c.frames.take().into_iter().map(Frame).collect(),
                ended: c.ended.get(),
            },
            None => Published {
                frames: vec![],
                ended: false,
            },
        }
    }
}

impl Run {
    /// Every frame published on output `name`, in order.
    pub fn frames(&self, name: &str) -> Result<&[Frame]> {
        Ok(&self.published(name)?.frames)
    }

    /// Whether output `name` sent end-of-stream.
    pub fn ended(&self, name: &str) -> Result<bool> {
        Ok(self.published(name)?.ended)
    }

    /// The node's last statistics record.
    pub fn stats(&self) -> &NodeStats {
        &self.stats
    }

    fn published(&self, name: &str) -> Result<&Published> {
        self.outputs.get(name).ok_or_else(|| {
            let known: Vec<&str> = self.outputs.keys().map(String::as_str).collect();
            misuse(format!(
                "no output {name:?} in the test's graph (outputs: {})",
                known.join(", ")
            ))
        })
    }
}

/// One published tensor.
pub struct Frame(FedFrame);

impl Frame {
    /// The header as the output stamped it (seq, epoch, publication time).
    pub fn header(&self) -> &TensorHeader {
        &self.0.header
    }

    /// Frame id, acquisition time and flags, as a consumer's input set would carry them.
    pub fn meta(&self) -> FrameMeta {
        let h = self.header();
        FrameMeta {
            frame_id: h.frame_id,
            acq_time_ns: h.acq_time_ns,
            flags: h.flags,
        }
    }

    /// Its extents, outermost first.
    pub fn shape(&self) -> &[u64] {
        self.header().shape()
    }

    /// The payload the node wrote.
    pub fn bytes(&self) -> &[u8] {
        self.0.payload.as_slice()
    }

    /// The payload as elements of `T`.
    pub fn as_slice<T: Element>(&self) -> Result<&[T]> {
        let dtype = self.header().dtype();
        if dtype != Some(T::DTYPE) {
            return Err(misuse(format!(
                "frame {} is {dtype:?}, not {}",
                self.header().frame_id,
                T::DTYPE
            )));
        }
        bytemuck::try_cast_slice(self.bytes())
            .map_err(|e| misuse(format!("cannot view the payload: {e}")))
    }
}
