//! The tensor message: a fixed `#[repr(C)]` header carried as the iceoryx2 user header,
//! followed by the payload bytes, written and read in place in shared memory.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Bumped whenever the header layout or the meaning of a field changes.
pub const HEADER_VERSION: u16 = 1;
/// Highest tensor rank the header can describe.
pub const MAX_RANK: usize = 6;
/// Payloads are aligned for the widest SIMD loads (AVX-512) and cache lines.
pub const PAYLOAD_ALIGN: usize = 64;
/// Largest payload one sample may carry. A port's shared-memory segment holds every sample
/// its queues and borrows may keep at once, so anything larger could not be allocated.
pub const MAX_PAYLOAD_BYTES: usize = 1 << 32;

/// Why a shape cannot be a sample's payload.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadSizeError {
    /// The byte count does not fit a `usize`.
    #[error("{dims:?} × {dtype} overflows a byte count")]
    Overflow {
        /// The shape's extents.
        dims: Vec<u64>,
        /// The element type.
        dtype: DType,
    },
    /// The payload would exceed [`MAX_PAYLOAD_BYTES`].
    #[error(
        "{dims:?} × {dtype} is {bytes} bytes, more than the {max} a sample may hold",
        max = MAX_PAYLOAD_BYTES
    )]
    TooLarge {
        /// The shape's extents.
        dims: Vec<u64>,
        /// The element type.
        dtype: DType,
        /// The payload's size in bytes.
        bytes: usize,
    },
}

/// Header flags. Downstream nodes OR the flags of their inputs into their outputs.
pub mod flags {
    /// The frame is missing data (e.g. lost UDP packets were zero-filled).
    pub const INCOMPLETE: u32 = 1 << 0;
    /// An input was degraded (e.g. the camera is blinded by smoke).
    pub const DEGRADED: u32 = 1 << 1;
    /// The producer has finished: no more frames follow on this output.
    pub const END_OF_STREAM: u32 = 1 << 2;
    /// An aligned input set was delivered without all of its partners.
    pub const PARTIAL_INPUTS: u32 = 1 << 3;
}

/// Element type of a tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum DType {
    /// `u8`: unsigned 8-bit integer (header code 1).
    U8 = 1,
    /// `u16`: unsigned 16-bit integer (code 2).
    U16 = 2,
    /// `i16`: signed 16-bit integer (code 3), e.g. raw ADC samples.
    I16 = 3,
    /// `i32`: signed 32-bit integer (code 4).
    I32 = 4,
    /// `u32`: unsigned 32-bit integer (code 5).
    U32 = 5,
    /// `u64`: unsigned 64-bit integer (code 6), e.g. the tick node's frame counter.
    U64 = 6,
    /// `f32`: IEEE 754 single precision (code 7).
    F32 = 7,
    /// `f64`: IEEE 754 double precision (code 8).
    F64 = 8,
    /// `c32`: complex f32, interleaved (re, im), as `num_complex::Complex32` (code 9).
    C32 = 9,
}

impl DType {
    /// Every dtype, in code order.
    pub const ALL: [DType; 9] = [
        DType::U8,
        DType::U16,
        DType::I16,
        DType::I32,
        DType::U32,
        DType::U64,
        DType::F32,
        DType::F64,
        DType::C32,
    ];

    /// Payload bytes of a tensor of this dtype with extents `dims`, in checked arithmetic:
    /// graph checks, port set-up and publishing all size payloads here, so a shape that
    /// `gradeflow check` accepts is one that the ports can carry.
    pub fn payload_bytes(self, dims: &[u64]) -> Result<usize, PayloadSizeError> {
        let bytes = dims
            .iter()
            .try_fold(self.size(), |n, &d| n.checked_mul(usize::try_from(d).ok()?))
            .ok_or_else(|| PayloadSizeError::Overflow {
                dims: dims.to_vec(),
                dtype: self,
            })?;
        if bytes > MAX_PAYLOAD_BYTES {
            return Err(PayloadSizeError::TooLarge {
                dims: dims.to_vec(),
                dtype: self,
                bytes,
            });
        }
        Ok(bytes)
    }

    /// Size of one element in bytes.
    pub fn size(self) -> usize {
        match self {
            DType::U8 => 1,
            DType::U16 | DType::I16 => 2,
            DType::I32 | DType::U32 | DType::F32 => 4,
            DType::U64 | DType::F64 | DType::C32 => 8,
        }
    }

    /// The name graph files and contracts spell it with (`"f32"`).
    pub fn name(self) -> &'static str {
        match self {
            DType::U8 => "u8",
            DType::U16 => "u16",
            DType::I16 => "i16",
            DType::I32 => "i32",
            DType::U32 => "u32",
            DType::U64 => "u64",
            DType::F32 => "f32",
            DType::F64 => "f64",
            DType::C32 => "c32",
        }
    }

    /// The dtype of a header's `dtype` byte; `None` for a code no dtype has.
    pub fn from_code(code: u8) -> Option<DType> {
        DType::ALL.into_iter().find(|d| *d as u8 == code)
    }

    /// The dtype [`DType::name`] spells `name`; `None` for an unknown name.
    pub fn from_name(name: &str) -> Option<DType> {
        DType::ALL.into_iter().find(|d| d.name() == name)
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Rust element types that a tensor payload can be viewed as.
pub trait Element: bytemuck::Pod {
    /// The dtype whose elements have this type's size and layout.
    const DTYPE: DType;
}

macro_rules! element {
    ($($t:ty => $d:ident),*) => { $(impl Element for $t { const DTYPE: DType = DType::$d; })* };
}
element!(u8 => U8, u16 => U16, i16 => I16, i32 => I32, u32 => U32, u64 => U64, f32 => F32, f64 => F64,
    num_complex::Complex32 => C32);

/// The header that precedes every tensor payload in shared memory.
///
/// All times are nanoseconds since the UNIX epoch (`CLOCK_REALTIME`), so they stay
/// meaningful across processes and, with synchronised clocks, across hosts.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("gradeflow.TensorHeader.v1")]
pub struct TensorHeader {
    /// Layout version, [`HEADER_VERSION`] when written; consumers refuse another.
    pub version: u16,
    /// [`DType`] code.
    pub dtype: u8,
    /// Number of dimensions, at most [`MAX_RANK`].
    pub rank: u8,
    /// Bit set of [`flags`].
    pub flags: u32,
    /// Extents of the first `rank` dimensions; the rest are zero.
    pub shape: [u64; MAX_RANK],
    /// Index of the source frame this tensor derives from; carried unchanged downstream.
    pub frame_id: u64,
    /// Per-output publish counter of this producer incarnation: gaps are lost samples.
    pub seq: u64,
    /// When the source frame was acquired, ns since the UNIX epoch.
    pub acq_time_ns: u64,
    /// When this tensor was published, ns since the UNIX epoch.
    pub pub_time_ns: u64,
    /// Restart epoch of the producing process (0 for its first start).
    pub epoch: u32,
    /// Always 0; keeps the header unpadded at 96 bytes.
    pub reserved: u32,
}

impl TensorHeader {
    /// A header for `dtype` and `shape`, or `None` when the rank exceeds [`MAX_RANK`].
    pub fn new(dtype: DType, shape: &[u64]) -> Option<TensorHeader> {
        if shape.len() > MAX_RANK {
            return None;
        }
        let mut dims = [0u64; MAX_RANK];
        dims[..shape.len()].copy_from_slice(shape);
        Some(TensorHeader {
            version: HEADER_VERSION,
            dtype: dtype as u8,
            rank: shape.len() as u8,
            flags: 0,
            shape: dims,
            frame_id: 0,
            seq: 0,
            acq_time_ns: 0,
            pub_time_ns: 0,
            epoch: 0,
            reserved: 0,
        })
    }

    /// The header's dtype; `None` when its code names none (a corrupt or foreign header).
    pub fn dtype(&self) -> Option<DType> {
        DType::from_code(self.dtype)
    }

    /// The extents of the `rank` dimensions (at most [`MAX_RANK`], even in a corrupt header).
    pub fn shape(&self) -> &[u64] {
        &self.shape[..usize::from(self.rank).min(MAX_RANK)]
    }

    /// Number of elements, or `None` when the shape overflows.
    pub fn elements(&self) -> Option<u64> {
        self.shape().iter().try_fold(1u64, |n, &d| n.checked_mul(d))
    }

    /// Payload size the header describes, or `None` for an unknown dtype or a size no
    /// sample may have.
    pub fn payload_bytes(&self) -> Option<usize> {
        self.dtype()?.payload_bytes(self.shape()).ok()
    }

    /// Whether the header carries [`flags::END_OF_STREAM`]: no frames follow on its output.
    pub fn is_end_of_stream(&self) -> bool {
        self.flags & flags::END_OF_STREAM != 0
    }

    /// The header as bytes, for recordings and network bridges.
    pub fn as_bytes(&self) -> &[u8] {
        // SAFETY: repr(C), only integer fields, no padding (checked by the layout test).
        unsafe {
            std::slice::from_raw_parts(
                (self as *const TensorHeader).cast::<u8>(),
                std::mem::size_of::<TensorHeader>(),
            )
        }
    }
}

/// Current wall-clock time in nanoseconds since the UNIX epoch.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_layout_is_stable_and_unpadded() {
        // 2+1+1+4 + 6*8 + 4*8 + 4+4 = 96 bytes: any change here breaks recordings and peers.
        assert_eq!(std::mem::size_of::<TensorHeader>(), 96);
        assert_eq!(std::mem::align_of::<TensorHeader>(), 8);
    }

    #[test]
    fn header_describes_payload() {
        let h = TensorHeader::new(DType::C32, &[64, 3, 4, 256]).unwrap();
        assert_eq!(h.shape(), &[64, 3, 4, 256]);
        assert_eq!(h.payload_bytes(), Some(64 * 3 * 4 * 256 * 8));
        assert!(TensorHeader::new(DType::U8, &[1; 7]).is_none());
    }

    #[test]
    fn dtype_codes_and_names_round_trip() {
        for d in DType::ALL {
            assert_eq!(DType::from_code(d as u8), Some(d));
            assert_eq!(DType::from_name(d.name()), Some(d));
        }
        assert_eq!(DType::from_code(0), None);
    }

    #[test]
    fn corrupt_header_does_not_overflow() {
        let mut h = TensorHeader::new(DType::F32, &[1]).unwrap();
        h.rank = 200;
        h.shape = [u64::MAX; MAX_RANK];
        assert_eq!(h.shape().len(), MAX_RANK);
        assert_eq!(h.payload_bytes(), None);
    }
}
