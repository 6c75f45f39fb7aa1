//! `gradeflow spectrum IN OUT.npy`: converts a raw capture offline into exactly the tensor
//! the `fft` node publishes, for preparing datasets and checking numerics without a graph.
//!
//! Inputs: a DCA1000 `.bin` (int16 IIQQ frames back to back, as mmWave Studio or xwr write
//! them), a red-rover radar directory (`iq`, `ts`, `valid`, `meta.json`), or the
//! `radar.npy` of a `gradeflow simulate` dataset.

use anyhow::{Context, Result, bail};
use clap::Args;
use gradeflow_fft::{AxisOptions, Complex32, Config, Magnitude, Processor, Representation};
use gradeflow_radar::recording::Recording;
use gradeflow_radar::{FmcwConfig, LaneOrder};
use npyz::WriterBuilder;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct SpectrumArgs {
    /// A `.bin` capture, a red-rover radar directory, or a simulated `radar.npy`.
    input: PathBuf,
    /// Where to write float32 `[N, doppler, elevation, azimuth, range, 2]`.
    output: PathBuf,
    /// Hann windows on range, Doppler and the angle axes (as the node's `*_window`).
    #[arg(long)]
    window: bool,
    /// Zero-pad azimuth to this many bins (0 = none).
    #[arg(long, default_value_t = 0)]
    azimuth_size: usize,
    /// Zero-pad elevation to this many bins (0 = none).
    #[arg(long, default_value_t = 0)]
    elevation_size: usize,
    /// `linear` (GRADE) or `sqrt` (GRT) magnitude.
    #[arg(long, default_value = "linear")]
    magnitude: String,
    #[arg(long, default_value_t = 1e-3)]
    scale: f32,
    /// How the int16 words pair into I and Q: `q_first` (mmWave SDK CLI profiles,
    /// red-rover, xwr, simulated data) or `i_first` (mmWave Studio captures).
    #[arg(long, default_value = "q_first")]
    lane_order: String,
}

/// Frames of int16 IIQQ, from whichever container the input is.
enum Source {
    Recording(Recording),
    Npy { data: Vec<i16>, frames: usize },
}

fn open(input: &PathBuf, raw_shape: &[usize]) -> Result<Source> {
    if input.is_dir() {
        return Ok(Source::Recording(Recording::open_rover(input)?));
    }
    if input.extension().is_some_and(|e| e == "npy") {
        let bytes =
            std::fs::read(input).with_context(|| format!("cannot read {}", input.display()))?;
        let npy = npyz::NpyFile::new(&bytes[..])
            .with_context(|| format!("{}: not a .npy file", input.display()))?;
        let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
        if shape.len() != 5 || shape[1..] != *raw_shape {
            bail!(
                "{}: shape {shape:?}, expected [N, {raw_shape:?}] int16 raw frames",
                input.display()
            );
        }
        let data: Vec<i16> = npy
            .into_vec()
            .with_context(|| format!("{}: not int16", input.display()))?;
        return Ok(Source::Npy {
            data,
            frames: shape[0],
        });
    }
    Ok(Source::Recording(Recording::open_raw(
        input,
        raw_shape.to_vec(),
    )?))
}

pub fn run(a: SpectrumArgs) -> Result<ExitCode> {
    let lanes = LaneOrder::from_name(&a.lane_order).with_context(|| {
        format!(
            "--lane-order {:?}: use {}",
            a.lane_order,
            LaneOrder::NAMES.join(" or ")
        )
    })?;
    let cfg = FmcwConfig::grt_indoor();
    let [l, t, r, n] = cfg.frame_shape();
    let raw_shape = [l, t, r, 2 * n];
    let mut source = open(&a.input, &raw_shape)?;
    let frames = match &source {
        Source::Recording(rec) => rec.frames,
        Source::Npy { frames, .. } => *frames,
    };
    let opt = |size: usize| AxisOptions {
        window: a.window,
        size: (size > 0).then_some(size),
    };
    let config = Config {
        range: opt(0),
        doppler: opt(0),
        elevation: opt(a.elevation_size),
        azimuth: opt(a.azimuth_size),
    };
    let mut processor = Processor::new(l, n, &config)?;
    let magnitude = Magnitude::from_name(&a.magnitude)
        .with_context(|| format!("--magnitude {:?}: use linear or sqrt", a.magnitude))?;
    let repr = Representation {
        magnitude,
        scale: a.scale,
    };
    let shape: Vec<u64> = [frames]
        .into_iter()
        .chain(processor.output_shape())
        .chain([2])
        .map(|d| d as u64)
        .collect();
    let file = std::fs::File::create(&a.output)
        .with_context(|| format!("cannot create {}", a.output.display()))?;
    let mut out = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape)
        .writer(std::io::BufWriter::new(file))
        .begin_nd()?;
    let bar = indicatif::ProgressBar::new(frames as u64);
    let mut words = vec![0i16; l * t * r * 2 * n];
    let mut iq = vec![Complex32::new(0.0, 0.0); l * t * r * n];
    let mut spectrum = vec![0f32; processor.output_len() * 2];
    for i in 0..frames {
        match &mut source {
            Source::Recording(rec) => rec.read_frame(i, &mut words)?,
            Source::Npy { data, .. } => {
                let len = words.len();
                words.copy_from_slice(&data[i * len..(i + 1) * len]);
            }
        }
        lanes.to_complex(&words, &mut iq)?;
        processor.represent(&iq, &repr, &mut spectrum)?;
        out.extend(spectrum.iter().copied())?;
        bar.inc(1);
    }
    out.finish()?;
    bar.finish();
    println!("{frames} frames → {} {shape:?} float32", a.output.display());
    Ok(ExitCode::SUCCESS)
}
