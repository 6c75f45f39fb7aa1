//! `gradeflow-radar`: the radar source. Every mode publishes the same tensor, the raw frame
//! as the DCA1000 delivers it: `raw`, c32 `[chirps, tx, rx, samples]` with int16 values,
//! frame id, acquisition time, and the INCOMPLETE flag on frames with lost packets.
//!
//! - `sim` (default): the FMCW simulator in the procedural building `building` (a seed);
//!   the same (building, frame) gives the same frame in any process.
//! - `replay`: a red-rover radar directory or a DCA1000 `.bin` at `path`, at the recorded
//!   speed × `speed` (0 = as fast as consumers take it), optionally looping.
//! - `dca1000`: live capture over UDP from a DCA1000EVM, optionally configuring it first.

use gradeflow_core::prelude::*;
use gradeflow_fft::iq_from_iiqq_into;
use gradeflow_radar::FmcwConfig;
use gradeflow_radar::dca1000::{self, Assembler, Control};
use gradeflow_radar::recording::Recording;
use gradeflow_radar::sim::{self, SimParams, Synthesizer};
use gradeflow_scene::Building;
use num_complex::Complex32;
use std::net::{IpAddr, SocketAddr};
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn main() -> ExitCode {
    let cfg = FmcwConfig::grt_indoor();
    let shape: Vec<Dim> = cfg
        .frame_shape()
        .iter()
        .map(|&d| Dim::Fixed(d as u64))
        .collect();
    let contract =
        Contract::new(
            "gradeflow-radar",
            "IWR1843 raw frames: simulated, replayed or captured live (DCA1000)",
        )
        .param(
            ParamContract::string("mode")
                .default("sim")
                .help("sim | replay | dca1000"),
        )
        .param(
            ParamContract::float("rate_hz")
                .min(0.0)
                .default(10.0)
                .help("sim, and replay of .bin files: frames per second"),
        )
        .param(
            ParamContract::int("building")
                .min(0.0)
                .default(0)
                .help("sim: building seed"),
        )
        .param(
            ParamContract::float("scene_fps")
                .above(0.0)
                .default(10.0)
                .help("sim: scene time per frame id"),
        )
        .param(
            ParamContract::float("noise")
                .min(0.0)
                .default(SimParams::default().noise)
                .help("sim: thermal noise per I/Q in ADC counts"),
        )
        .param(
            ParamContract::path("path")
                .default("")
                .help("replay: red-rover radar directory or DCA1000 .bin"),
        )
        .param(
            ParamContract::float("speed")
                .min(0.0)
                .default(1.0)
                .help("replay: 1 = recorded speed, 0 = as fast as possible"),
        )
        .param(
            ParamContract::bool("loop")
                .default(false)
                .help("replay: start over at the end"),
        )
        .param(
            ParamContract::string("bind")
                .default("192.168.33.30")
                .help("dca1000: host address"),
        )
        .param(
            ParamContract::int("data_port")
                .range(1.0, 65535.0)
                .default(dca1000::DEFAULT_DATA_PORT as i64),
        )
        .param(
            ParamContract::string("fpga")
                .default("192.168.33.180")
                .help("dca1000: card address"),
        )
        .param(
            ParamContract::int("config_port")
                .range(1.0, 65535.0)
                .default(dca1000::DEFAULT_CONFIG_PORT as i64)
                .help("dca1000: the card's config port"),
        )
        .param(
            ParamContract::int("host_config_port")
                .range(0.0, 65535.0)
                .default(dca1000::DEFAULT_CONFIG_PORT as i64)
                .help("dca1000: local port for config replies (0 = any)"),
        )
        .param(
            ParamContract::bool("configure")
                .default(true)
                .help("dca1000: send the start-up command sequence"),
        )
        .param(
            ParamContract::int("packet_delay_us")
                .min(0.0)
                .default(25)
                .help("dca1000: delay between packets"),
        )
        .param(ParamContract::string("radar_cli").default("").help(
            "dca1000: the radar's CLI UART (e.g. /dev/ttyACM0); empty = configured elsewhere",
        ))
        .param(
            ParamContract::path("radar_cfg")
                .default("")
                .help("dca1000: mmWave CLI profile sent line by line over radar_cli"),
        )
        .output(PortContract::new("raw").dtype(DType::C32).shape(shape));
    run_node(contract, |ctx| {
        let mode: String = ctx.param("mode")?;
        match mode.as_str() {
            "sim" => run_sim(ctx, &cfg),
            "replay" => run_replay(ctx, &cfg),
            "dca1000" => run_capture(ctx, &cfg),
            other => Err(Error::Param {
                name: "mode".into(),
                message: format!("unknown mode {other:?} (sim, replay, dca1000)"),
            }),
        }
    })
}

fn shape(cfg: &FmcwConfig) -> Vec<u64> {
    cfg.frame_shape().iter().map(|&d| d as u64).collect()
}

fn run_sim(ctx: &mut NodeContext, cfg: &FmcwConfig) -> Result<()> {
    let seed: u64 = ctx.param("building")?;
    let scene_fps: f64 = ctx.param("scene_fps")?;
    let params = SimParams {
        noise: ctx.param("noise")?,
        ..SimParams::default()
    };
    let building = Building::generate(seed);
    let synth = Synthesizer::new(cfg.clone());
    let out = ctx.output("raw")?;
    let shape = shape(cfg);
    let mut pacer = ctx.pacer(ctx.param("rate_hz")?);
    let mut clipped = 0;
    while let Some(meta) = ctx.next_frame(&mut pacer) {
        let scene = building.snapshot(meta.frame_id, scene_fps, cfg.max_range() as f32 + 1.0);
        let points = sim::scatterers(&scene, cfg, &params);
        let noise_seed = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ meta.frame_id;
        out.publish_typed::<Complex32>(meta, &shape, |buf| {
            let report = synth.synthesize(&points, params.noise, noise_seed, buf);
            if report.clipped > 0 {
                clipped += report.clipped;
                tracing::warn!(
                    "frame {}: {} samples clipped at the ADC range ({clipped} so far)",
                    meta.frame_id,
                    report.clipped
                );
            }
        })?;
    }
    Ok(())
}

fn run_replay(ctx: &mut NodeContext, cfg: &FmcwConfig) -> Result<()> {
    let path: String = ctx.param("path")?;
    if path.is_empty() {
        return Err(Error::Param {
            name: "path".into(),
            message: "replay needs a recording".into(),
        });
    }
    let path = ctx.graph().dir().join(path);
    let [l, t, r, n] = cfg.frame_shape();
    let raw_shape = vec![l, t, r, 2 * n];
    let mut rec = if path.is_dir() {
        Recording::open_rover(&path)
    } else {
        Recording::open_raw(&path, raw_shape.clone())
    }
    .map_err(|e| Error::Param {
        name: "path".into(),
        message: e.to_string(),
    })?;
    if rec.frame_shape != raw_shape {
        return Err(Error::Param {
            name: "path".into(),
            message: format!(
                "recorded frames are {:?}, this radar configuration needs {raw_shape:?}",
                rec.frame_shape
            ),
        });
    }
    let period = 1.0 / ctx.param::<f64>("rate_hz")?.max(1e-3);
    let times = rec
        .timestamps
        .clone()
        .unwrap_or_else(|| (0..rec.frames).map(|i| i as f64 * period).collect());
    let mut clock = ctx.replay_clock(times, period, ctx.param("speed")?, ctx.param("loop")?);
    let out = ctx.output("raw")?;
    let shape = shape(cfg);
    let mut iiqq = vec![0i16; l * t * r * 2 * n];
    while let Some((frame_id, i)) = ctx.next_record(&mut clock) {
        rec.read_frame(i, &mut iiqq).map_err(|e| Error::Param {
            name: "path".into(),
            message: e.to_string(),
        })?;
        let mut meta = FrameMeta::acquired_now(frame_id);
        if rec.valid.as_ref().is_some_and(|v| !v[i]) {
            meta.flags |= flags::INCOMPLETE;
        }
        out.publish_typed::<Complex32>(meta, &shape, |buf| {
            iq_from_iiqq_into(&iiqq, buf).expect("buffer sized from the same shape");
        })?;
    }
    Ok(())
}

fn run_capture(ctx: &mut NodeContext, cfg: &FmcwConfig) -> Result<()> {
    let addr = |key: &str, port: &str| -> Result<SocketAddr> {
        let ip: String = ctx.param(key)?;
        let ip: IpAddr = ip.parse().map_err(|e| Error::Param {
            name: key.into(),
            message: format!("{ip:?}: {e}"),
        })?;
        Ok(SocketAddr::new(ip, ctx.param::<u16>(port)?))
    };
    let data = addr("bind", "data_port")?;
    let socket = dca1000::bind_data_socket(data, 16 << 20)
        .map_err(|e| Error::Usage(format!("cannot listen on {data}: {e}")))?;
    let control = if ctx.param::<bool>("configure")? {
        let card = addr("fpga", "config_port")?;
        let bind = SocketAddr::new(data.ip(), ctx.param::<u16>("host_config_port")?);
        let c = Control::connect(bind, card, Duration::from_secs(1))
            .map_err(|e| Error::Usage(e.to_string()))?;
        c.start(ctx.param("packet_delay_us")?)
            .map_err(|e| Error::Usage(e.to_string()))?;
        tracing::info!("DCA1000 at {card} configured and recording");
        Some(c)
    } else {
        None
    };
    // The radar is configured and started after the card records, so no chirp is missed.
    let (port, profile): (String, String) = (ctx.param("radar_cli")?, ctx.param("radar_cfg")?);
    if !port.is_empty() {
        let profile = ctx.graph().dir().join(profile);
        let n = gradeflow_radar::cli::configure(&port, &profile, Duration::from_secs(2))
            .map_err(|e| Error::Usage(e.to_string()))?;
        tracing::info!(
            "radar at {port}: {n} profile commands from {} accepted",
            profile.display()
        );
    }
    let [l, t, r, n] = cfg.frame_shape();
    let mut assembler = Assembler::new(l * t * r * n * 4);
    let out = ctx.output("raw")?;
    let shape = shape(cfg);
    let mut buf = vec![0u8; 65536];
    let mut iiqq = vec![0i16; l * t * r * 2 * n];
    let mut first: Option<u64> = None;
    let mut published = 0u64;
    let mut last_log = Instant::now();
    let limit = ctx.frame_limit();
    let mut result = Ok(());
    while ctx.running() && limit.is_none_or(|m| published < m) {
        let n = match socket.recv(&mut buf) {
            Ok(n) => n,
            // Timeouts let the loop notice a stop request; a signal interrupts the read.
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                continue;
            }
            Err(e) => {
                result = Err(Error::Usage(format!("capture socket: {e}")));
                break;
            }
        };
        let mut frames = vec![];
        assembler.push(&buf[..n], now_ns(), |f| frames.push(f));
        for f in frames {
            let base = *first.get_or_insert(f.index);
            for (o, b) in iiqq.iter_mut().zip(f.bytes.chunks_exact(2)) {
                *o = i16::from_le_bytes([b[0], b[1]]);
            }
            let meta = FrameMeta {
                frame_id: f.index - base,
                acq_time_ns: f.time_ns,
                flags: if f.complete { 0 } else { flags::INCOMPLETE },
            };
            out.publish_typed::<Complex32>(meta, &shape, |dst| {
                iq_from_iiqq_into(&iiqq, dst).expect("buffer sized from the same shape");
            })?;
            published += 1;
        }
        if last_log.elapsed() > Duration::from_secs(5) {
            last_log = Instant::now();
            tracing::info!("capture: {:?}", assembler.stats);
        }
    }
    tracing::info!("capture ended: {:?}", assembler.stats);
    if let Some(c) = control
        && let Err(e) = c.stop()
    {
        tracing::warn!("{e}");
    }
    result
}
