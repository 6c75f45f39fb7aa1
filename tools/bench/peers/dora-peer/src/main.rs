//! dora-rs 1.1 Rust node, either side of a `gradeflow bench peers` turn, started by
//! `dora run` from the dataflow that `gradeflow bench` fills in.
//!
//! The sender sends with `send_output_raw`, dora's zero-copy path: it allocates the sample
//! in the node's zenoh shared-memory pool (when the message fits it and is at least dora's
//! zero-copy threshold, 4 KiB), writes the Arrow IPC framing, and the closure fills the
//! payload in place. The receiver borrows the bytes of the `UInt8Array` it is handed,
//! without a copy, and writes its result to `--result` (a node's stdout goes to dora's log).

use anyhow::{Context, Result, bail};
use clap::Parser;
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, MetadataParameters};
use gradeflow_bench_protocol::{
    Collector, PeerParams, Role, STAMP_LEN, fill_and_stamp, now_ns, read_stamp,
};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    params: PeerParams,
    /// The receiver's result file (JSON `PeerResult`).
    #[arg(long, required_if_eq("role", "rx"))]
    result: Option<PathBuf>,
}

/// The dataflow's output of the sender and input of the receiver.
const PORT: &str = "data";
/// The receiver gives up when no event comes for this long.
const SILENCE: Duration = Duration::from_secs(30);

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.params.role {
        Role::Tx => tx(&cli.params),
        Role::Rx => rx(&cli.params, cli.result.as_deref().expect("required for rx")),
    }
}

fn tx(p: &PeerParams) -> Result<()> {
    let (mut node, _events) = DoraNode::init_from_env().map_err(anyhow::Error::msg)?;
    let output = DataId::from(PORT.to_string());
    for (i, pause) in p.schedule() {
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
        node.send_output_raw(
            output.clone(),
            MetadataParameters::default(),
            STAMP_LEN + p.bytes,
            |msg| fill_and_stamp(msg, i),
        )
        .map_err(anyhow::Error::msg)?;
    }
    Ok(())
}

fn rx(p: &PeerParams, result: &std::path::Path) -> Result<()> {
    let (_node, mut events) = DoraNode::init_from_env().map_err(anyhow::Error::msg)?;
    let mut c = Collector::new(p);
    let mut seen = 0u64;
    let why = loop {
        // The stream ends once the sender has exited: dora dropped the messages not seen
        // (it does in long bursts of small ones); the result counts them as lost.
        let Some(event) = events.recv_timeout(SILENCE) else {
            break None;
        };
        let now = now_ns();
        match event {
            Event::Input { data, .. } => {
                let msg: &[u8] = (&data).try_into().map_err(anyhow::Error::msg)?;
                if msg.len() != STAMP_LEN + p.bytes {
                    bail!(
                        "a message of {} bytes, expected {}",
                        msg.len(),
                        STAMP_LEN + p.bytes
                    );
                }
                let (frame, sent) = read_stamp(msg).context("unstamped message")?;
                seen += 1;
                if c.record(frame, sent, now) {
                    break None;
                }
            }
            // dora's own timeout event, or dora asking the node to stop early.
            Event::Error(e) => break Some(format!("dora error after {seen} messages: {e}")),
            // The sender's close can overtake messages still in flight: read on.
            _ => {}
        }
    };
    let out = c.finish();
    let tmp = result.with_extension("tmp");
    std::fs::write(&tmp, serde_json::to_vec(&out)?)?;
    std::fs::rename(&tmp, result)?;
    match why {
        Some(why) => bail!("{why}; {} of {} lost", out.lost, p.total()),
        None => Ok(()),
    }
}
