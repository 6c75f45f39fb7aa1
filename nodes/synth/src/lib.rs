//! `gradeflow-synth`: a synthetic tensor source of any dtype and shape at a fixed rate.
//!
//! Every payload byte is `frame_id % 251` and the first 8 bytes hold the frame id
//! (little endian), so `gradeflow-sink` with `verify = true` can check payload integrity.
//! With `from_file`, every frame instead carries the file's bytes (a fixed test tensor).
//!
//! The body is [`run`] and the contract [`contract`], so the node is tested in process
//! (`tests/in_process.rs`, through `gradeflow_core::testing`); `main` only runs them.

#![warn(missing_docs)]

use gradeflow_core::prelude::*;
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct SynthParams {
    /// frames per second; 0 = as fast as consumers take them
    #[param(default = 30.0, min = 0.0)]
    pub rate_hz: f64,
    /// element type
    // Read by the SDK, which gives the output this dtype.
    #[param(default = "f32")]
    pub dtype: String,
    /// tensor shape, e.g. [128, 256]
    #[param(min = 1.0)]
    pub shape: Vec<u64>,
    /// end the stream after this many frames (0: run until stopped)
    #[param(default = 0, min = 0.0)]
    pub frames: u64,
    /// raw little-endian tensor to publish every frame
    #[param(path)]
    pub from_file: Option<PathBuf>,
}

/// What the node accepts and produces: one output whose dtype and shape are its params.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-synth",
        "synthetic tensors of a given dtype and shape",
    )
    .params::<SynthParams>()
    .output(
        PortContract::new("tensor")
            .dtype_from_param("dtype")
            .shape_from_param("shape"),
    )
}

/// Publish a frame on `tensor` at `rate_hz` until `frames` (or the frame limit) is
/// reached or the node is stopped.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let SynthParams {
        rate_hz: rate,
        shape,
        frames,
        from_file,
        ..
    } = ctx.params()?;
    let out = ctx.output("tensor")?;
    let fixed = if let Some(path) = from_file {
        let bytes = std::fs::read(&path).map_err(|e| Error::Param {
            name: "from_file".into(),
            message: format!("cannot read {}: {e}", path.display()),
        })?;
        let want = shape.iter().product::<u64>() as usize * out.spec().dtype.size();
        if bytes.len() != want {
            return Err(Error::Param {
                name: "from_file".into(),
                message: format!(
                    "{} holds {} bytes, shape {shape:?} needs {want}",
                    path.display(),
                    bytes.len()
                ),
            });
        }
        Some(bytes)
    } else {
        None
    };
    let mut pacer = ctx.pacer(rate);
    while let Some(meta) = ctx.next_frame(&mut pacer) {
        if frames > 0 && meta.frame_id >= frames {
            break;
        }
        match &fixed {
            Some(bytes) => out.publish(meta, &shape, |buf| buf.copy_from_slice(bytes))?,
            None => out.publish(meta, &shape, |buf| fill_pattern(buf, meta.frame_id))?,
        }
    }
    Ok(())
}

/// The integrity pattern of frame `frame_id`: every byte `frame_id % 251`, then the frame
/// id in the first 8 bytes when they fit.
fn fill_pattern(buf: &mut [u8], frame_id: u64) {
    buf.fill((frame_id % 251) as u8);
    if buf.len() >= 8 {
        buf[..8].copy_from_slice(&frame_id.to_le_bytes());
    }
}
