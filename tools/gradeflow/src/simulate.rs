//! `gradeflow simulate`: a dataset for training and evaluation from the scene simulator.
//!
//! The format (documented in `docs/dataset.md`) is a directory of `.npy` arrays with the
//! frame as the leading axis, plus `meta.json`:
//! - `radar.npy`: int16 `[N, 64, 3, 4, 512]` raw IIQQ frames as the DCA1000 delivers them,
//!   or with `--radar spectrum` float32 `[N, 64, 2, 8, 256, 2]`, the `fft` node's output;
//! - `rgb.npy` / `clear.npy`: uint8 `[N, H, W, 3]` with and without smoke;
//! - `depth.npy`: float32 `[N, H, W]` z-depth in metres, NaN = invalid;
//! - `smoke.npy`: float32 `[N, 3]` IR reading, extinction β (1/m), mean transmission;
//! - `intrinsics.npy`: float32 `[N, 4]` fx, fy, cx, cy;
//! - `building.npy`, `frame.npy`: uint64 `[N]`, the building seed and frame id.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use gradeflow_camera::{Camera, Intrinsics};
use gradeflow_fft::{Complex32, Config, Processor, Representation};
use gradeflow_radar::FmcwConfig;
use gradeflow_radar::sim::{self, SimParams, Synthesizer};
use gradeflow_scene::Building;
use npyz::WriterBuilder;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args)]
pub struct SimulateArgs {
    /// Output directory (created; must be empty or absent).
    out: PathBuf,
    /// Frames in all.
    #[arg(long, default_value_t = 1000)]
    frames: u64,
    /// Buildings the frames are spread over, with seeds `first-building ..`.
    #[arg(long, default_value_t = 10)]
    buildings: u64,
    /// Seed of the first building. Keep train and test ranges disjoint (the default test
    /// split starts at 1000).
    #[arg(long, default_value_t = 0)]
    first_building: u64,
    /// Frame ids advance by this much between samples of a building (0.1 s per frame id).
    #[arg(long, default_value_t = 5)]
    stride: u64,
    #[arg(long, value_enum, default_value_t = RadarOut::Raw)]
    radar: RadarOut,
    /// Peak smoke extinction in 1/m (0: clear only).
    #[arg(long, default_value_t = 0.32)]
    max_beta: f32,
    #[arg(long, default_value_t = 256)]
    width: usize,
    #[arg(long, default_value_t = 128)]
    height: usize,
    #[arg(long, default_value_t = 90.0)]
    hfov_deg: f32,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum, Debug)]
pub enum RadarOut {
    /// int16 IIQQ raw frames (786 KiB a frame).
    Raw,
    /// float32 magnitude/phase spectrum (2 MiB a frame).
    Spectrum,
}

struct Npy<T: npyz::Serialize + npyz::AutoSerialize> {
    writer: npyz::NpyWriter<T, BufWriter<File>>,
}

impl<T: npyz::Serialize + npyz::AutoSerialize> Npy<T> {
    fn create(dir: &Path, name: &str, shape: &[u64]) -> Result<Npy<T>> {
        let path = dir.join(name);
        let file =
            File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let writer = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(BufWriter::new(file))
            .begin_nd()?;
        Ok(Npy { writer })
    }

    fn push(&mut self, values: &[T]) -> Result<()> {
        for v in values {
            self.writer.push(v)?;
        }
        Ok(())
    }
}

pub fn run(a: SimulateArgs) -> Result<ExitCode> {
    if a.buildings == 0 || a.frames == 0 {
        bail!("--frames and --buildings must be positive");
    }
    if a.out.exists() && std::fs::read_dir(&a.out)?.next().is_some() {
        bail!("{} exists and is not empty", a.out.display());
    }
    std::fs::create_dir_all(&a.out)?;
    let cfg = FmcwConfig::grt_indoor();
    let params = SimParams::default();
    let synth = Synthesizer::new(cfg.clone());
    let k = Intrinsics::with_hfov(a.width, a.height, a.hfov_deg);
    let camera = Camera::new(k, cfg.max_range() as f32);
    let n = a.frames;
    let (h, w) = (a.height as u64, a.width as u64);
    let [l, t, r, s] = cfg.frame_shape().map(|d| d as u64);
    let mut processor = Processor::new(cfg.loops, cfg.samples, &Config::default())?;
    let repr = Representation::default();
    let spec_shape: Vec<u64> = processor
        .output_shape()
        .iter()
        .map(|&d| d as u64)
        .chain([2])
        .collect();
    let mut radar_raw = (a.radar == RadarOut::Raw)
        .then(|| Npy::<i16>::create(&a.out, "radar.npy", &[n, l, t, r, 2 * s]))
        .transpose()?;
    let mut radar_spec = (a.radar == RadarOut::Spectrum)
        .then(|| Npy::<f32>::create(&a.out, "radar.npy", &[&[n][..], &spec_shape].concat()))
        .transpose()?;
    let mut rgb = Npy::<u8>::create(&a.out, "rgb.npy", &[n, h, w, 3])?;
    let mut clear = Npy::<u8>::create(&a.out, "clear.npy", &[n, h, w, 3])?;
    let mut depth = Npy::<f32>::create(&a.out, "depth.npy", &[n, h, w])?;
    let mut smoke_out = Npy::<f32>::create(&a.out, "smoke.npy", &[n, 3])?;
    let mut intr = Npy::<f32>::create(&a.out, "intrinsics.npy", &[n, 4])?;
    let mut building_ids = Npy::<u64>::create(&a.out, "building.npy", &[n])?;
    let mut frame_ids = Npy::<u64>::create(&a.out, "frame.npy", &[n])?;

    let bar = indicatif::ProgressBar::new(n);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}",
        )
        .expect("valid template"),
    );
    let mut frame = vec![Complex32::new(0.0, 0.0); (l * t * r * s) as usize];
    let mut words = vec![0i16; frame.len() * 2];
    let mut spectrum = vec![0f32; processor.output_len() * 2];
    let per_building = n.div_ceil(a.buildings);
    let mut building = Building::generate(a.first_building);
    for i in 0..n {
        let b = a.first_building + i / per_building;
        if building.seed != b {
            building = Building::generate(b);
        }
        let frame_id = (i % per_building) * a.stride;
        let scene = building.snapshot(frame_id, 10.0, cfg.max_range() as f32 + 1.0);
        let points = sim::scatterers(&scene, &cfg, &params);
        synth.synthesize(
            &points,
            params.noise,
            b.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ frame_id,
            &mut frame,
        );
        if let Some(out) = &mut radar_raw {
            sim::to_iiqq(&frame, &mut words);
            out.push(&words)?;
        }
        if let Some(out) = &mut radar_spec {
            processor.represent(&frame, &repr, &mut spectrum)?;
            out.push(&spectrum)?;
        }
        let (smoke, img) = camera.render_scheduled(&scene, a.max_beta);
        rgb.push(&img.rgb)?;
        clear.push(&img.clear)?;
        depth.push(&img.depth)?;
        smoke_out.push(&[img.ir, smoke.beta, img.mean_transmission])?;
        intr.push(&k.as_array())?;
        building_ids.push(&[b])?;
        frame_ids.push(&[frame_id])?;
        bar.inc(1);
    }
    bar.finish();
    for w in [
        radar_raw.map(|x| x.writer.finish()),
        radar_spec.map(|x| x.writer.finish()),
    ]
    .into_iter()
    .flatten()
    {
        w?;
    }
    rgb.writer.finish()?;
    clear.writer.finish()?;
    depth.writer.finish()?;
    smoke_out.writer.finish()?;
    intr.writer.finish()?;
    building_ids.writer.finish()?;
    frame_ids.writer.finish()?;
    let meta = serde_json::json!({
        "format": "gradeflow-sim-v1",
        "frames": n,
        "buildings": (a.first_building..a.first_building + a.buildings).collect::<Vec<_>>(),
        "frame_stride": a.stride,
        "scene_fps": 10.0,
        "radar": {
            "array": "radar.npy",
            "kind": format!("{:?}", a.radar).to_lowercase(),
            "config": "grt-indoor",
            "range_resolution_m": cfg.range_resolution(),
            "max_range_m": cfg.max_range(),
            "velocity_resolution_mps": cfg.velocity_resolution(),
            "spectrum": { "layout": "[doppler, elevation, azimuth, range, (magnitude, phase)]",
                          "magnitude": "linear × 1e-3", "phase": "angle mod 2π / 2π" },
        },
        "camera": { "width": a.width, "height": a.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                    "depth": "z-depth in metres, NaN = invalid (beyond max range or no return)" },
        "smoke": { "max_beta": a.max_beta, "columns": ["ir", "beta_per_m", "mean_transmission"],
                   "strata": { "light": "ir < 2000", "medium": "2000 <= ir < 4000", "heavy": "ir >= 4000" } },
    });
    std::fs::write(
        a.out.join("meta.json"),
        serde_json::to_string_pretty(&meta)?,
    )?;
    println!(
        "wrote {n} frames of {} buildings to {}",
        a.buildings,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
