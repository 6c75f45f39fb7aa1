//! `gradeflow-synth`: a synthetic tensor source of any dtype and shape at a fixed rate.
//!
//! Every payload byte is `frame_id % 251` and the first 8 bytes hold the frame id
//! (little endian), so `gradeflow-sink` with `verify = true` can check payload integrity.
//! With `from_file`, every frame instead carries the file's bytes (a fixed test tensor).

use gradeflow_core::prelude::*;
use std::process::ExitCode;

fn main() -> ExitCode {
    let contract = Contract::new(
        "gradeflow-synth",
        "synthetic tensors of a given dtype and shape",
    )
    .param(
        ParamContract::float("rate_hz")
            .default(30.0)
            .min(0.0)
            .help("frames per second; 0 = as fast as consumers take them"),
    )
    .param(
        ParamContract::string("dtype")
            .default("f32")
            .help("element type"),
    )
    .param(
        ParamContract::array("shape")
            .required()
            .min(1.0)
            .help("tensor shape, e.g. [128, 256]"),
    )
    .param(
        ParamContract::int("frames")
            .default(0)
            .min(0.0)
            .help("end the stream after this many frames (0: run until stopped)"),
    )
    .param(
        ParamContract::path("from_file")
            .default("")
            .help("raw little-endian tensor to publish every frame"),
    )
    .output(
        PortContract::new("tensor")
            .dtype_from_param("dtype")
            .shape_from_param("shape"),
    );
    run_node(contract, |ctx| {
        let rate: f64 = ctx.param("rate_hz")?;
        let shape: Vec<u64> = ctx.param("shape")?;
        let frames: u64 = ctx.param("frames")?;
        let from_file: String = ctx.param("from_file")?;
        let out = ctx.output("tensor")?;
        let fixed = if from_file.is_empty() {
            None
        } else {
            let path = ctx.graph().dir().join(&from_file);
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
