//! The `gradeflow-dataset` node: its [`contract`] and its body [`run`]. It replays a
//! `gradeflow simulate` split as a graph source, so a graph — `gradeflow eval` above all —
//! sees exactly the held-out frames a model card was scored on.
//!
//! Each output the graph declares is read from its array: `spectrum` (radar.npy written
//! with `--radar spectrum`), `raw` (radar.npy of int16 IIQQ frames, as the radar node
//! publishes them), `rgb`, `clear`, `depth`, `intrinsics`, `smoke`. Frame ids count the
//! frames replayed, from 0 (dataset index `start`) on.

use crate::FrameArray;
use crate::format::{Array, RadarKind};
use gradeflow_core::prelude::*;
use gradeflow_fft::{Complex32, iq_from_iiqq_into};
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct DatasetParams {
    /// the split's directory (meta.json and the .npy arrays)
    #[param(path)]
    pub path: PathBuf,
    /// first frame index
    #[param(min = 0.0, default = 0)]
    pub start: u64,
    /// frames to replay (0: to the end)
    #[param(min = 0.0, default = 0)]
    pub frames: u64,
    /// 0: as fast as the consumers take them (use lossless inputs)
    #[param(min = 0.0, default = 0.0)]
    pub rate_hz: f64,
    /// start over at the end (frame ids keep counting)
    #[param(default = false)]
    pub r#loop: bool,
}

/// (output, the array it replays, our dtype)
const ARRAYS: [(&str, Array, DType); 7] = [
    ("spectrum", Array::Radar(RadarKind::Spectrum), DType::F32),
    ("raw", Array::Radar(RadarKind::Raw), DType::C32),
    ("rgb", Array::Rgb, DType::U8),
    ("clear", Array::Clear, DType::U8),
    ("depth", Array::Depth, DType::F32),
    ("intrinsics", Array::Intrinsics, DType::F32),
    ("smoke", Array::Smoke, DType::F32),
];

/// What the node produces: any of its outputs the graph declares, each of its array's
/// dtype (the shape is the array's, checked at start).
pub fn contract() -> Contract {
    let mut contract = Contract::new(
        "gradeflow-dataset",
        "replays a `gradeflow simulate` split (.npy) frame by frame",
    )
    .params::<DatasetParams>();
    for (name, _, dtype) in ARRAYS {
        contract = contract.output(PortContract::new(name).dtype(dtype).optional());
    }
    contract
}

/// Replay the split's frames on every declared output, until the split (or `frames`) ends,
/// the frame limit, or a stop; with `loop`, start over at the end.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let DatasetParams {
        path: dir,
        start,
        frames: limit,
        rate_hz: rate,
        r#loop: looping,
    } = ctx.params()?;
    let mut streams = Vec::new();
    for (name, source, _) in ARRAYS {
        if !ctx.spec().outputs.contains_key(name) {
            continue;
        }
        let (file, descr) = (source.file(), source.descr());
        let array = FrameArray::open(&dir.join(file))
            .context(ErrorKind::Configuration, "cannot open the dataset")?;
        if array.descr() != descr {
            return Err(Error::Contract(format!(
                "output `{name}` needs {file} of {descr}, it holds {}",
                array.descr()
            )));
        }
        let mut shape = array.frame_shape().to_vec();
        if name == "raw" {
            // IIQQ int16 lanes → complex: the last axis halves.
            *shape.last_mut().unwrap() /= 2;
        }
        let want: Vec<usize> = shape.iter().map(|&d| d as usize).collect();
        ctx.expect_output_shape(name, &want)?;
        streams.push((name, array, shape, ctx.output(name)?));
    }
    let Some(total) = streams.iter().map(|s| s.1.frames()).min() else {
        return Err(Error::Contract(
            "the graph declares none of this node's outputs".into(),
        ));
    };
    if start >= total {
        return Err(Error::Param {
            name: "start".into(),
            message: format!("{start} is past the split's {total} frames"),
        });
    }
    let count = if limit == 0 {
        total - start
    } else {
        limit.min(total - start)
    };
    let period = if rate > 0.0 { 1.0 / rate } else { 0.0 };
    let times: Vec<f64> = (0..count).map(|i| i as f64 * period).collect();
    let mut clock = ctx.replay_clock(times, period, if rate > 0.0 { 1.0 } else { 0.0 }, looping);
    let mut iiqq: Vec<i16> = Vec::new();
    while let Some((frame, index)) = ctx.next_record(&mut clock) {
        let meta = FrameMeta::acquired_now(frame);
        let i = start + index as u64;
        for (name, array, shape, out) in &streams {
            let mut read = Ok(());
            if *name == "raw" {
                iiqq.resize(array.frame_bytes() / 2, 0);
                array
                    .read(i, bytemuck::cast_slice_mut(&mut iiqq))
                    .context(ErrorKind::Io, "cannot read the dataset")?;
                out.publish_typed::<Complex32>(meta, shape, |dst| {
                    read =
                        iq_from_iiqq_into(&iiqq, dst).map_err(|e| Error::Contract(e.to_string()));
                })?;
            } else {
                out.publish(meta, shape, |buf| {
                    read = array
                        .read(i, buf)
                        .context(ErrorKind::Io, "cannot read the dataset")
                })?;
            }
            read?;
        }
    }
    for (_, _, _, out) in &streams {
        out.finish()?;
    }
    Ok(())
}
