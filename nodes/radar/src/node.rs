//! The `gradeflow-radar` node: its [`contract`] and its body [`run`]. Every mode publishes
//! the same tensor, the raw frame as the DCA1000 delivers it: `raw`, c32
//! `[chirps, tx, rx, samples]` with int16 values, frame id, acquisition time, and the
//! INCOMPLETE flag on frames with lost packets.
//!
//! - `sim` (default): the FMCW simulator in the procedural building `building` (a seed);
//!   the same (building, frame) gives the same frame in any process.
//! - `replay`: a red-rover radar directory or a DCA1000 `.bin` at `path`, at the recorded
//!   speed × `speed` (0 = as fast as consumers take it), optionally looping.
//! - `dca1000`: live capture over UDP from a DCA1000EVM, optionally configuring it first.
//!
//! `profile` picks the chirp profile (every one has the same frame shape, so the output's
//! contract does not depend on it) and `lane_order` how a capture's int16 words pair up
//! into I and Q (see [`crate::lanes`]).

use crate::BuildingRadar;
use crate::dca1000::monitor::{Counts, Monitor};
use crate::dca1000::{self, Assembler, Control, Datagrams};
use crate::recording::Recording;
use crate::sim::{SimParams, Synthesizer};
use crate::{FmcwConfig, LaneOrder};
use gradeflow_core::prelude::*;
use gradeflow_scene::Building;
use num_complex::Complex32;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The node's params.
#[derive(Params)]
pub struct RadarParams {
    /// sim | replay | dca1000
    #[param(default = "sim", one_of = ["sim", "replay", "dca1000"])]
    pub mode: String,
    /// chirp profile: grt_indoor (4.37 cm bins to 11.2 m) | rover_outdoor (8.74 cm to 22.4 m)
    #[param(default = "grt_indoor", one_of = FmcwConfig::PROFILES)]
    pub profile: String,
    /// replay and dca1000: q_first (mmWave SDK CLI profiles, red-rover, xwr) | i_first (mmWave
    /// Studio)
    #[param(default = "q_first", one_of = LaneOrder::NAMES)]
    pub lane_order: String,
    /// sim, and replay of .bin files: frames per second
    #[param(min = 0.0, default = 10.0)]
    pub rate_hz: f64,
    /// sim: building seed
    #[param(min = 0.0, default = 0)]
    pub building: u64,
    /// sim: scene time per frame id
    #[param(above = 0.0, default = 10.0)]
    pub scene_fps: f64,
    /// sim: thermal noise per I/Q in ADC counts (each building's radar draws its own within ±3 dB)
    #[param(min = 0.0, default = SimParams::default().noise)]
    pub noise: f64,
    /// replay: red-rover radar directory or DCA1000 .bin
    #[param(path)]
    pub path: Option<PathBuf>,
    /// replay: 1 = recorded speed, 0 = as fast as possible
    #[param(min = 0.0, default = 1.0)]
    pub speed: f64,
    /// replay: start over at the end
    #[param(default = false)]
    pub r#loop: bool,
    /// dca1000: host address
    #[param(default = "192.168.33.30")]
    pub bind: String,
    /// dca1000: host port the card streams its data to
    #[param(min = 1.0, max = 65535.0, default = dca1000::DEFAULT_DATA_PORT)]
    pub data_port: u16,
    /// dca1000: card address
    #[param(default = "192.168.33.180")]
    pub fpga: String,
    /// dca1000: the card's config port
    #[param(min = 1.0, max = 65535.0, default = dca1000::DEFAULT_CONFIG_PORT)]
    pub config_port: u16,
    /// dca1000: local port for config replies (0 = any)
    #[param(min = 0.0, max = 65535.0, default = dca1000::DEFAULT_CONFIG_PORT)]
    pub host_config_port: u16,
    /// dca1000: send the start-up command sequence
    #[param(default = true)]
    pub configure: bool,
    /// dca1000: delay between packets
    #[param(min = 0.0, default = 25)]
    pub packet_delay_us: u16,
    /// dca1000: socket receive buffer in bytes (the kernel caps it at net.core.rmem_max)
    #[param(min = 0.0, default = 16 << 20)]
    pub recv_buffer: usize,
    /// dca1000: read the socket on a thread of its own, so publishing never costs packets
    #[param(default = true)]
    pub receive_thread: bool,
    /// dca1000: the radar's CLI UART (e.g. /dev/ttyACM0); empty = configured elsewhere
    #[param(default)]
    pub radar_cli: String,
    /// dca1000: mmWave CLI profile sent line by line over radar_cli
    #[param(path)]
    pub radar_cfg: Option<PathBuf>,
}

/// What the node produces: `raw`, c32 frames of the shape every chirp profile shares.
pub fn contract() -> Contract {
    let shape: Vec<Dim> = FmcwConfig::grt_indoor()
        .frame_shape()
        .iter()
        .map(|&d| Dim::Fixed(d as u64))
        .collect();
    Contract::new(
        "gradeflow-radar",
        "IWR1843 raw frames: simulated, replayed or captured live (DCA1000)",
    )
    .params::<RadarParams>()
    .output(PortContract::new("raw").dtype(DType::C32).shape(shape))
}

/// Simulate, replay or capture frames on `raw` until stopped, at the frame limit, or at
/// the end of a replay that does not loop.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let p: RadarParams = ctx.params()?;
    let profile = &p.profile;
    let cfg = FmcwConfig::profile(profile).ok_or_else(|| Error::Param {
        name: "profile".into(),
        message: format!(
            "unknown chirp profile {profile:?} ({})",
            FmcwConfig::PROFILES.join(", ")
        ),
    })?;
    let lanes = &p.lane_order;
    let lanes = LaneOrder::from_name(lanes).ok_or_else(|| Error::Param {
        name: "lane_order".into(),
        message: format!(
            "unknown lane order {lanes:?} ({})",
            LaneOrder::NAMES.join(", ")
        ),
    })?;
    let profile = Profile {
        name: profile.clone(),
        cfg,
        lanes,
    };
    match p.mode.as_str() {
        "sim" => run_sim(ctx, &p, &profile.cfg),
        "replay" => run_replay(ctx, &p, &profile),
        "dca1000" => run_capture(ctx, &p, &profile),
        other => Err(Error::Param {
            name: "mode".into(),
            message: format!("unknown mode {other:?} (sim, replay, dca1000)"),
        }),
    }
}

/// How the frames are to be read: the chirp profile and the lane order.
struct Profile {
    name: String,
    cfg: FmcwConfig,
    lanes: LaneOrder,
}

impl Profile {
    /// For messages: which profile a file or stream was read with.
    fn describe(&self) -> String {
        let [l, t, r, n] = self.cfg.frame_shape();
        format!(
            "chirp profile {} ({:.3} MHz/µs, {l} loops × {t} TX × {r} RX × {n} samples: {} bytes a frame)",
            self.name,
            self.cfg.slope_hz_per_s / 1e12,
            l * t * r * n * 4
        )
    }
}

fn shape(cfg: &FmcwConfig) -> Vec<u64> {
    cfg.frame_shape().iter().map(|&d| d as u64).collect()
}

fn run_sim(ctx: &mut NodeContext, p: &RadarParams, cfg: &FmcwConfig) -> Result<()> {
    let (seed, scene_fps) = (p.building, p.scene_fps);
    let building = Building::generate(seed);
    let radar = BuildingRadar::new(
        &building,
        &SimParams {
            noise: p.noise,
            ..SimParams::default()
        },
    );
    let synth = Synthesizer::new(cfg.clone());
    let out = ctx.output("raw")?;
    let shape = shape(cfg);
    let mut pacer = ctx.pacer(p.rate_hz);
    let mut clipped = 0;
    while let Some(meta) = ctx.next_frame(&mut pacer) {
        let scene = building.snapshot(meta.frame_id, scene_fps, cfg.max_range() as f32 + 1.0);
        let points = radar.scatterers(&scene, cfg);
        let noise_seed = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ meta.frame_id;
        out.publish_typed::<Complex32>(meta, &shape, |buf| {
            let report = synth.synthesize(&points, radar.params().noise, noise_seed, buf);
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

fn run_replay(ctx: &mut NodeContext, p: &RadarParams, profile: &Profile) -> Result<()> {
    let cfg = &profile.cfg;
    let Some(path) = &p.path else {
        return Err(Error::Param {
            name: "path".into(),
            message: "replay needs a recording".into(),
        });
    };
    let [l, t, r, n] = cfg.frame_shape();
    let raw_shape = vec![l, t, r, 2 * n];
    // Neither a `.bin` nor red-rover's metadata records the chirp parameters, so the frame
    // size (and red-rover's declared shape) is all a recording can be checked against.
    let mut rec = if path.is_dir() {
        Recording::open_rover(path)
    } else {
        Recording::open_raw(path, raw_shape.clone())
    }
    .map_err(|e| Error::Param {
        name: "path".into(),
        message: format!("{e}; read with the {}", profile.describe()),
    })?;
    if rec.frame_shape != raw_shape {
        return Err(Error::Param {
            name: "path".into(),
            message: format!(
                "recorded frames are {:?}, the {} needs {raw_shape:?}",
                rec.frame_shape,
                profile.describe()
            ),
        });
    }
    let period = 1.0 / p.rate_hz.max(1e-3);
    let times = rec
        .timestamps
        .clone()
        .unwrap_or_else(|| (0..rec.frames).map(|i| i as f64 * period).collect());
    let mut clock = ctx.replay_clock(times, period, p.speed, p.r#loop);
    let out = ctx.output("raw")?;
    let shape = shape(cfg);
    let mut words = vec![0i16; l * t * r * 2 * n];
    while let Some((frame_id, i)) = ctx.next_record(&mut clock) {
        rec.read_frame(i, &mut words).map_err(|e| Error::Param {
            name: "path".into(),
            message: e.to_string(),
        })?;
        let mut meta = FrameMeta::acquired_now(frame_id);
        if rec.valid.as_ref().is_some_and(|v| !v[i]) {
            meta.flags |= flags::INCOMPLETE;
        }
        out.publish_typed::<Complex32>(meta, &shape, |buf| {
            profile
                .lanes
                .to_complex(&words, buf)
                .expect("buffer sized from the same shape");
        })?;
    }
    Ok(())
}

fn run_capture(ctx: &mut NodeContext, p: &RadarParams, profile: &Profile) -> Result<()> {
    let cfg = &profile.cfg;
    let addr = |key: &str, ip: &str, port: u16| -> Result<SocketAddr> {
        let ip: IpAddr = ip.parse().map_err(|e| Error::Param {
            name: key.into(),
            message: format!("{ip:?}: {e}"),
        })?;
        Ok(SocketAddr::new(ip, port))
    };
    let data = addr("bind", &p.bind, p.data_port)?;
    let asked = p.recv_buffer;
    let socket = dca1000::bind_data_socket(data, asked)
        .with_context(ErrorKind::Io, || format!("cannot listen on {data}"))?;
    // Linux reports twice what it grants (the rest is its bookkeeping), capped by rmem_max.
    let granted = socket2::SockRef::from(&socket)
        .recv_buffer_size()
        .with_context(ErrorKind::Io, || format!("capture socket on {data}"))?;
    let threaded = p.receive_thread;
    let mut datagrams = if threaded {
        Datagrams::threaded(socket, dca1000::receiver::CHANNEL_DATAGRAMS)
    } else {
        Datagrams::inline(socket)
    }
    .with_context(ErrorKind::Io, || format!("capture socket on {data}"))?;
    let control = if p.configure {
        let card = addr("fpga", &p.fpga, p.config_port)?;
        let bind = SocketAddr::new(data.ip(), p.host_config_port);
        let c = Control::connect(bind, card, Duration::from_secs(1))
            .context(ErrorKind::Io, "cannot reach the DCA1000")?;
        c.start(p.packet_delay_us)
            .context(ErrorKind::Io, "cannot start the DCA1000")?;
        tracing::info!("DCA1000 at {card} configured and recording");
        Some(c)
    } else {
        None
    };
    // The radar is configured and started after the card records, so no chirp is missed.
    let port = &p.radar_cli;
    if !port.is_empty() {
        let radar_cfg = p.radar_cfg.as_ref().ok_or_else(|| Error::Param {
            name: "radar_cfg".into(),
            message: format!("radar_cli is {port:?}: name the profile to send over it"),
        })?;
        let n = crate::cli::configure(port, radar_cfg, Duration::from_secs(2))
            .context(ErrorKind::Io, "cannot configure the radar")?;
        tracing::info!(
            "radar at {port}: {n} profile commands from {} accepted",
            radar_cfg.display()
        );
    }
    tracing::info!(
        "capturing on {data} with the {}, {:?} lanes, receive thread {}, receive buffer \
         {granted} bytes (asked {asked})",
        profile.describe(),
        profile.lanes,
        if threaded { "on" } else { "off" }
    );
    let [l, t, r, n] = cfg.frame_shape();
    let mut assembler = Assembler::new(l * t * r * n * 4);
    let out = ctx.output("raw")?;
    let shape = shape(cfg);
    let mut words = vec![0i16; l * t * r * 2 * n];
    // Frame ids are the assembler's indices counted from the first frame published, after
    // the last id an earlier incarnation sent: they never go backwards or repeat, across
    // lost packets, resyncs and restarts alike.
    let resume = ctx.first_frame_id();
    let mut first: Option<u64> = None;
    let mut published = 0u64;
    let mut monitor = Monitor::new(Instant::now());
    let counts = |a: &Assembler, d: &Datagrams| Counts {
        assembler: a.stats,
        dropped: d.dropped(),
    };
    let limit = ctx.frame_limit();
    let mut result = Ok(());
    let mut frames = vec![];
    while ctx.running() && limit.is_none_or(|m| published < m) {
        match datagrams.recv() {
            Ok(Some((datagram, time_ns))) => {
                assembler.push(datagram, time_ns, |f| frames.push(f));
            }
            Ok(None) => {}
            Err(e) => {
                result = Err(e).with_context(ErrorKind::Io, || format!("capture socket on {data}"));
                break;
            }
        }
        for f in frames.drain(..) {
            let base = *first.get_or_insert(f.index);
            for (o, b) in words.iter_mut().zip(f.bytes.chunks_exact(2)) {
                *o = i16::from_le_bytes([b[0], b[1]]);
            }
            let meta = FrameMeta {
                frame_id: resume + f.index - base,
                acq_time_ns: f.time_ns,
                flags: if f.complete { 0 } else { flags::INCOMPLETE },
            };
            out.publish_typed::<Complex32>(meta, &shape, |dst| {
                profile
                    .lanes
                    .to_complex(&words, dst)
                    .expect("buffer sized from the same shape");
            })?;
            published += 1;
        }
        monitor.update(&counts(&assembler, &datagrams), Instant::now());
    }
    monitor.finish(&counts(&assembler, &datagrams));
    drop(datagrams);
    if let Some(c) = control
        && let Err(e) = c.stop()
    {
        tracing::warn!("{e}");
    }
    result
}
