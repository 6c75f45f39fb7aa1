//! `gradeflow-synth`: a synthetic tensor source of any dtype and shape at a fixed rate.
//!
//! Every payload byte is `frame_id % 251` and the first 8 bytes hold the frame id
//! (little endian), so `gradeflow-sink` with `verify = true` can check payload integrity.
//! With `from_file`, every frame instead carries the file's bytes (a fixed test tensor).

use gradeflow_core::prelude::*;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Params)]
struct SynthParams {
    /// frames per second; 0 = as fast as consumers take them
    #[param(default = 30.0, min = 0.0)]
    rate_hz: f64,
    /// element type
    // Read by the SDK, which gives the output this dtype.
    #[param(default = "f32")]
    #[allow(dead_code)]
    dtype: String,
    /// tensor shape, e.g. [128, 256]
    #[param(min = 1.0)]
    shape: Vec<u64>,
    /// end the stream after this many frames (0: run until stopped)
    #[param(default = 0, min = 0.0)]
    frames: u64,
    /// raw little-endian tensor to publish every frame
    #[param(path)]
    from_file: Option<PathBuf>,
}

fn main() -> ExitCode {
    let contract = Contract::new(
        "gradeflow-synth",
        "synthetic tensors of a given dtype and shape",
    )
    .params::<SynthParams>()
    .output(
        PortContract::new("tensor")
            .dtype_from_param("dtype")
            .shape_from_param("shape"),
    );
    run_node(contract, |ctx| {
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
    })
}

fn fill_pattern(buf: &mut [u8], frame_id: u64) {
    buf.fill((frame_id % 251) as u8);
    if buf.len() >= 8 {
        buf[..8].copy_from_slice(&frame_id.to_le_bytes());
    }
}
