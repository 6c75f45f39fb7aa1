//! What [`Inputs`](super::Inputs) delivers: the [`Received`] tensors of one frame, read in
//! place.

use super::in_process::FedFrame;
use super::meta::FrameMeta;
use crate::error::{Error, Result};
use crate::tensor::{DType, Element, TensorHeader};
use crate::transport::Ipc;
use iceoryx2::sample::Sample;

/// Where a received tensor lives.
pub(super) enum Payload {
    /// An iceoryx2 sample in shared memory, read without copying.
    Shared(Sample<Ipc, [u8], TensorHeader>),
    /// A frame a test fed ([`crate::testing`]).
    Fed(FedFrame),
}

impl Payload {
    pub(super) fn header(&self) -> &TensorHeader {
        match self {
            Payload::Shared(s) => s.user_header(),
            Payload::Fed(f) => &f.header,
        }
    }

    /// The whole payload, which may be longer than the header's tensor.
    pub(super) fn bytes(&self) -> &[u8] {
        match self {
            Payload::Shared(s) => s.payload(),
            Payload::Fed(f) => f.payload.as_slice(),
        }
    }
}

/// One received tensor, read in place.
pub struct Received {
    pub(super) payload: Payload,
    /// The tensor's size in bytes, checked against the payload on receipt.
    pub(super) bytes: usize,
}

impl std::fmt::Debug for Received {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Received")
            .field("header", self.header())
            .finish()
    }
}

impl Received {
    /// The tensor's header, as its producer sent it.
    pub fn header(&self) -> &TensorHeader {
        self.payload.header()
    }

    /// The source frame it belongs to.
    pub fn frame_id(&self) -> u64 {
        self.header().frame_id
    }

    /// Its extents, outermost first.
    pub fn shape(&self) -> &[u64] {
        self.header().shape()
    }

    /// Its element type.
    pub fn dtype(&self) -> DType {
        self.header().dtype().expect("validated on receipt")
    }

    /// The tensor's bytes (the payload may be longer).
    pub fn bytes(&self) -> &[u8] {
        &self.payload.bytes()[..self.bytes]
    }

    /// The payload as elements of `T`, without copying.
    pub fn as_slice<T: Element>(&self) -> Result<&[T]> {
        if T::DTYPE != self.dtype() {
            return Err(Error::Port(format!(
                "tensor is {}, not {}",
                self.dtype(),
                T::DTYPE
            )));
        }
        bytemuck::try_cast_slice(self.bytes())
            .map_err(|e| Error::Port(format!("cannot view payload: {e}")))
    }
}

/// Inputs of one frame, aligned by frame id.
pub struct InputSet {
    pub(super) names: Vec<String>,
    pub(super) items: Vec<Option<Received>>,
    pub(super) meta: FrameMeta,
}

impl InputSet {
    /// Frame id, earliest acquisition time and merged flags of the set: pass it to
    /// `publish` so results carry their source frame.
    pub fn meta(&self) -> FrameMeta {
        self.meta
    }

    /// The frame id the set was aligned on.
    pub fn frame_id(&self) -> u64 {
        self.meta.frame_id
    }

    /// Input `name`'s tensor, `None` when it is missing from a partial set or unknown.
    pub fn try_get(&self, name: &str) -> Option<&Received> {
        let i = self.names.iter().position(|n| n == name)?;
        self.items[i].as_ref()
    }

    /// Input `name`'s tensor, or an error saying whether it is missing from a partial set
    /// or not an input at all.
    pub fn get(&self, name: &str) -> Result<&Received> {
        self.try_get(name).ok_or_else(|| {
            if self.names.iter().any(|n| n == name) {
                Error::Port(format!(
                    "input {name:?} missing from partial set {}",
                    self.meta.frame_id
                ))
            } else {
                Error::Port(format!(
                    "no input {name:?} (inputs: {})",
                    self.names.join(", ")
                ))
            }
        })
    }

    /// `(name, tensor)` for every input present in the set.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Received)> {
        self.names
            .iter()
            .zip(&self.items)
            .filter_map(|(n, r)| r.as_ref().map(|r| (n.as_str(), r)))
    }
}
