//! `gradeflow-radar`: the radar source. One output contract for every mode: the raw frame
//! as the DCA1000 delivers it, `[chirps, tx, rx, samples]` complex with int16 values, with
//! frame id, acquisition time and an incomplete flag.
//!
//! Modes: `sim` (default) simulates the GRT indoor configuration in a procedural building
//! chosen by `building` (a seed). The same (building, frame) gives the same frame anywhere.

use gradeflow_core::prelude::*;
use gradeflow_radar::FmcwConfig;
use gradeflow_radar::sim::{self, SimParams, Synthesizer};
use gradeflow_scene::Building;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cfg = FmcwConfig::grt_indoor();
    let shape: Vec<Dim> = cfg
        .frame_shape()
        .iter()
        .map(|&d| Dim::Fixed(d as u64))
        .collect();
    let contract = Contract::new(
        "gradeflow-radar",
        "IWR1843 raw frames: simulated, live (DCA1000) or replayed",
    )
    .param(ParamContract::string("mode").default("sim").help("sim"))
    .param(
        ParamContract::float("rate_hz")
            .default(10.0)
            .help("frames per second"),
    )
    .param(
        ParamContract::int("building")
            .default(0)
            .help("sim: building seed"),
    )
    .param(
        ParamContract::float("scene_fps")
            .default(10.0)
            .help("sim: scene time per frame id (independent of rate_hz)"),
    )
    .param(
        ParamContract::float("noise")
            .default(SimParams::default().noise)
            .help("sim: thermal noise per I/Q in ADC counts"),
    )
    .output(PortContract::new("raw").dtype(DType::C32).shape(shape));
    run_node(contract, |ctx| {
        let mode: String = ctx.param("mode")?;
        if mode != "sim" {
            return Err(Error::Param {
                name: "mode".into(),
                message: format!("unknown mode {mode:?} (supported: sim)"),
            });
        }
        let rate: f64 = ctx.param("rate_hz")?;
        let seed: u64 = ctx.param("building")?;
        let scene_fps: f64 = ctx.param("scene_fps")?;
        let params = SimParams {
            noise: ctx.param("noise")?,
            ..SimParams::default()
        };
        let building = Building::generate(seed);
        let synth = Synthesizer::new(cfg.clone());
        let out = ctx.output("raw")?;
        let shape: Vec<u64> = cfg.frame_shape().iter().map(|&d| d as u64).collect();
        let mut pacer = ctx.pacer(rate);
        let mut clipped_total = 0;
        while let Some(meta) = ctx.next_frame(&mut pacer) {
            let scene = building.snapshot(meta.frame_id, scene_fps, cfg.max_range() as f32 + 1.0);
            let points = sim::scatterers(&scene, &cfg, &params);
            let noise_seed = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ meta.frame_id;
            out.publish_typed::<num_complex::Complex32>(meta, &shape, |buf| {
                let report = synth.synthesize(&points, params.noise, noise_seed, buf);
                if report.clipped > 0 {
                    clipped_total += report.clipped;
                    tracing::warn!(
                        "frame {}: {} samples clipped at the ADC range ({clipped_total} so far)",
                        meta.frame_id,
                        report.clipped
                    );
                }
            })?;
        }
        Ok(())
    })
}
