//! The protocol every `gradeflow bench` peer follows, whatever carries its messages.
//!
//! The sender sends `warmup + count` paced messages, then `burst` back-to-back ones
//! (lossless, so the receiver's rate is the throughput); for each it fills the whole
//! payload with the frame's byte, stamps the time and sends. The receiver takes the time
//! as soon as a message is available to it and hands it to a [`Collector`], which prints a
//! [`PeerResult`] at the end.
//!
//! gradeflow's own peers and the peer frameworks' (tools/bench/peers, a workspace of its
//! own) share this crate, so a comparison between them is one of transports only.
#![warn(missing_docs)]

mod collector;
mod params;
mod result;
mod stamp;

pub use collector::Collector;
pub use params::{PeerParams, Role};
pub use result::PeerResult;
pub use stamp::{STAMP_LEN, fill_and_stamp, read_stamp};

/// The time as the senders stamp it and the receivers read it: ns since the Unix epoch.
///
/// Wall-clock time, so that processes agree without sharing a clock handle; the same clock
/// as `gradeflow_core::tensor::now_ns`, which stamps the SDK's frames.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
