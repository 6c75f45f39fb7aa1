//! `gradeflow simulate`: a dataset for training and evaluation from the scene simulator, in
//! the split format of `gradeflow-dataset` (`nodes/dataset/src/format.rs`, documented in
//! `docs/frontend.md`), which its node replays.

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use gradeflow_camera::{Camera, Intrinsics};
use gradeflow_dataset::format::{CameraMeta, FORMAT, Meta, RadarKind, RadarMeta, SmokeMeta};
use gradeflow_dataset::writer::{Frame, Radar, SplitWriter};
use gradeflow_fft::{Complex32, Config, Processor, Representation};
use gradeflow_radar::sim::{self, SimParams, Synthesizer};
use gradeflow_radar::{BuildingRadar, FmcwConfig};
use gradeflow_scene::Building;
use std::path::PathBuf;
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
    #[arg(long, default_value_t = gradeflow_camera::MAX_BETA)]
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

impl RadarOut {
    fn kind(self) -> RadarKind {
        match self {
            RadarOut::Raw => RadarKind::Raw,
            RadarOut::Spectrum => RadarKind::Spectrum,
        }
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
    let [l, t, r, s] = cfg.frame_shape().map(|d| d as u64);
    let mut processor = Processor::new(cfg.loops, cfg.samples, &Config::default())?;
    let repr = Representation::default();
    let spec_shape: Vec<u64> = processor
        .output_shape()
        .iter()
        .map(|&d| d as u64)
        .chain([2])
        .collect();
    let radar_shape: Vec<u64> = match a.radar {
        RadarOut::Raw => vec![l, t, r, 2 * s],
        RadarOut::Spectrum => spec_shape,
    };
    let meta = Meta {
        format: FORMAT.into(),
        frames: n,
        buildings: (a.first_building..a.first_building + a.buildings).collect(),
        frame_stride: a.stride,
        scene_fps: 10.0,
        radar: RadarMeta::new(
            a.radar.kind(),
            "grt-indoor",
            cfg.range_resolution(),
            cfg.max_range(),
            cfg.velocity_resolution(),
        ),
        camera: CameraMeta::new(a.width, a.height, k.as_array()),
        smoke: SmokeMeta::new(a.max_beta),
    };
    let mut split = SplitWriter::create(&a.out, meta, &radar_shape)?;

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
    let mut radar = BuildingRadar::new(&building, &params);
    for i in 0..n {
        let b = a.first_building + i / per_building;
        if building.seed != b {
            building = Building::generate(b);
            radar = BuildingRadar::new(&building, &params);
        }
        let frame_id = (i % per_building) * a.stride;
        let scene = building.snapshot(frame_id, 10.0, cfg.max_range() as f32 + 1.0);
        let points = radar.scatterers(&scene, &cfg);
        synth.synthesize(
            &points,
            radar.params().noise,
            b.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ frame_id,
            &mut frame,
        );
        let radar = match a.radar {
            RadarOut::Raw => {
                sim::to_iiqq(&frame, &mut words);
                Radar::Raw(&words)
            }
            RadarOut::Spectrum => {
                processor.represent(&frame, &repr, &mut spectrum)?;
                Radar::Spectrum(&spectrum)
            }
        };
        let (smoke, img) = camera.render_scheduled(&scene, a.max_beta);
        split.push(&Frame {
            radar,
            rgb: &img.rgb,
            clear: img
                .clear
                .as_ref()
                .expect("the camera renders the clear view"),
            depth: &img.depth,
            smoke: [img.ir, smoke.beta, img.mean_transmission],
            intrinsics: k.as_array(),
            building: b,
            frame: frame_id,
        })?;
        bar.inc(1);
    }
    bar.finish();
    split.finish()?;
    println!(
        "wrote {n} frames of {} buildings to {}",
        a.buildings,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
