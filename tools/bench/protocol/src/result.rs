//! What a receiver reports.

use serde::{Deserialize, Serialize};

/// A receiver's measurement of one turn, printed as one JSON line.
#[derive(Serialize, Deserialize, Debug)]
pub struct PeerResult {
    /// One-way latency of each timed message, in ns.
    pub latencies_ns: Vec<u64>,
    /// Messages per second over the burst.
    pub burst_msgs_per_s: f64,
    /// Messages of the turn that never arrived: 0 for a lossless transport; dora-rs drops
    /// some of a long burst of small messages.
    #[serde(default)]
    pub lost: u64,
}

impl PeerResult {
    /// Print it on stdout, where the bench reads it.
    pub fn emit(&self) -> serde_json::Result<()> {
        println!("{}", serde_json::to_string(self)?);
        Ok(())
    }
}
