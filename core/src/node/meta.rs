//! The metadata that travels with a frame through the graph.

use crate::tensor::now_ns;

/// Metadata that travels with a frame through the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameMeta {
    /// The source frame's number, by which inputs are aligned.
    pub frame_id: u64,
    /// When the source acquired the frame (ns since the Unix epoch; 0: unknown).
    pub acq_time_ns: u64,
    /// [`flags`](crate::tensor::flags) such as degraded or partial inputs.
    pub flags: u32,
}

impl FrameMeta {
    /// A new source frame acquired now.
    pub fn acquired_now(frame_id: u64) -> FrameMeta {
        FrameMeta {
            frame_id,
            acq_time_ns: now_ns(),
            flags: 0,
        }
    }
}
