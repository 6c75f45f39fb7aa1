//! `gradeflow-sink`: counts what arrives on any number of inputs, measures end-to-end
//! latency (in the run summary), optionally verifies `gradeflow-synth` payloads, and can
//! write a JSON report of every frame id it saw — what the integration tests check.
//!
//! The body is [`run`] and the contract [`contract`], so the node is tested in process
//! (`tests/in_process.rs`, through `gradeflow_core::testing`); `main` only runs them.

#![warn(missing_docs)]

use gradeflow_core::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Duration;

#[derive(Default, Serialize)]
struct InputReport {
    frames: u64,
    first_frame: Option<u64>,
    last_frame: Option<u64>,
    /// Frame ids skipped between consecutive receipts.
    gaps: u64,
    /// Frame ids received again or out of order.
    repeats: u64,
    corrupt: u64,
    flagged_incomplete: u64,
}

#[derive(Serialize)]
struct Report {
    node: String,
    epoch: u32,
    inputs: BTreeMap<String, InputReport>,
}

/// The node's params.
#[derive(Params)]
pub struct SinkParams {
    /// simulated processing time per frame (a slow consumer)
    // At most an hour, so the delay always fits a Duration.
    #[param(default = 0.0, min = 0.0, max = 3_600_000.0)]
    pub delay_ms: f64,
    /// check gradeflow-synth payload patterns
    #[param(default = false)]
    pub verify: bool,
    /// write a JSON report of received frames to this file at exit
    #[param(default)]
    pub report: String,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-sink",
        "counts frames and measures end-to-end latency",
    )
    .any_inputs()
    .params::<SinkParams>()
}

/// Count every frame of every input until all have ended, then write the report.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let SinkParams {
        delay_ms,
        verify,
        report: report_path,
    } = ctx.params()?;
    let delay = Duration::from_secs_f64(delay_ms / 1e3);
    let mut report = Report {
        node: ctx.id().into(),
        epoch: ctx.epoch(),
        inputs: BTreeMap::new(),
    };
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        for (name, x) in set.iter() {
            let r = report.inputs.entry(name.to_string()).or_default();
            let f = x.frame_id();
            match r.last_frame {
                Some(last) if f <= last => r.repeats += 1,
                Some(last) => r.gaps += f - last - 1,
                None => r.first_frame = Some(f),
            }
            r.last_frame = Some(r.last_frame.map_or(f, |l| l.max(f)));
            r.frames += 1;
            if x.header().flags & flags::INCOMPLETE != 0 {
                r.flagged_incomplete += 1;
            }
            if verify && !pattern_ok(x.bytes(), f) {
                r.corrupt += 1;
            }
        }
        if !delay.is_zero() && !ctx.sleep(delay) {
            break;
        }
    }
    if !report_path.is_empty() {
        let json = serde_json::to_string_pretty(&report)
            .context(ErrorKind::Io, "cannot serialise the report")?;
        std::fs::write(&report_path, json)
            .with_context(ErrorKind::Io, || format!("cannot write {report_path}"))?;
    }
    Ok(())
}

fn pattern_ok(bytes: &[u8], frame_id: u64) -> bool {
    let fill = (frame_id % 251) as u8;
    if bytes.len() >= 8 {
        bytes[..8] == frame_id.to_le_bytes() && bytes[8..].iter().all(|b| *b == fill)
    } else {
        bytes.iter().all(|b| *b == fill)
    }
}
