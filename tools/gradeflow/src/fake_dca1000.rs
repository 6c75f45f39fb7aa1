//! `gradeflow fake-dca1000`: streams simulated frames to a capture the way a DCA1000 does,
//! with optional fault injection, to exercise a live-capture graph without hardware.

use anyhow::Result;
use clap::Args;
use gradeflow_fft::Complex32;
use gradeflow_radar::dca1000::fake::{FakeDca1000, Faults};
use gradeflow_radar::sim::{self, SimParams, Synthesizer};
use gradeflow_radar::{BuildingRadar, FmcwConfig};
use gradeflow_scene::Building;
use std::net::SocketAddr;
use std::process::ExitCode;

#[derive(Args)]
pub struct FakeArgs {
    /// Where the capture listens (the radar node's `bind`:`data_port`).
    #[arg(long, default_value = "127.0.0.1:4098")]
    to: SocketAddr,
    #[arg(long, default_value_t = 100)]
    frames: u64,
    /// Building seed of the simulated scene.
    #[arg(long, default_value_t = 1000)]
    building: u64,
    /// Stream rate in Mb/s (GRT indoor needs about 126).
    #[arg(long, default_value_t = 160.0)]
    mbps: f64,
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    #[arg(long, default_value_t = 0.0)]
    reorder: f64,
    #[arg(long, default_value_t = 0.0)]
    duplicate: f64,
    #[arg(long, default_value_t = 0.0)]
    truncate: f64,
}

pub fn run(a: FakeArgs) -> Result<ExitCode> {
    let cfg = FmcwConfig::grt_indoor();
    let building = Building::generate(a.building);
    let synth = Synthesizer::new(cfg.clone());
    let radar = BuildingRadar::new(&building, &SimParams::default());
    let n = cfg.frame_shape().iter().product::<usize>();
    let mut frame = vec![Complex32::new(0.0, 0.0); n];
    let mut words = vec![0i16; 2 * n];
    let faults = Faults {
        loss: a.loss,
        reorder: a.reorder,
        duplicate: a.duplicate,
        truncate: a.truncate,
    };
    let mut fake = FakeDca1000::new(a.to, faults, Some(a.mbps * 1e6), a.building)?;
    let (mut packets, mut damaged) = (0, 0);
    for f in 0..a.frames {
        let scene = building.snapshot(f, 10.0, cfg.max_range() as f32 + 1.0);
        synth.synthesize(
            &radar.scatterers(&scene, &cfg),
            radar.params().noise,
            f,
            &mut frame,
        );
        sim::to_iiqq(&frame, &mut words);
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let sent = fake.send_frames([bytes.as_slice()])?;
        packets += sent.packets;
        damaged += sent.damaged_frames.len();
    }
    println!(
        "sent {} frames in {packets} packets to {}; {damaged} damaged by injected faults",
        a.frames, a.to
    );
    Ok(ExitCode::SUCCESS)
}
