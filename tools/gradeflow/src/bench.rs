//! `gradeflow bench ipc`: one-way latency and throughput between two processes, for the
//! gradeflow SDK, raw iceoryx2 in the same wake-up mode, and a copying Unix-socket baseline,
//! all in one run.
//!
//! Every transport does the same work per message: the sender fills the whole payload,
//! stamps the time and sends; the receiver takes the time as soon as the message is
//! available to it (for the socket, once every byte has been read: that is its copy).
//!
//! The transports take turns: each size runs in `--rounds` rounds, every transport once per
//! round with new processes, and each transport's samples are pooled over the rounds. On a
//! small VM where a process pair lands on the vCPUs moves its p50 by up to 2× from one start
//! to the next; pooled over many starts, neither that nor a slow minute decides a figure.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use gradeflow_core::contract::{Contract, PortContract};
use gradeflow_core::graph::Graph;
use gradeflow_core::node::{FrameMeta, NodeContext};
use gradeflow_core::tensor::{DType, PAYLOAD_ALIGN, TensorHeader, now_ns};
use gradeflow_core::transport::{self, Ipc};
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

#[derive(Subcommand)]
pub enum BenchCmd {
    /// What the Zenoh bridge costs: local edge latency, CPU, remote hop latency.
    Bridge(crate::bench_bridge::BridgeArgs),
    /// Inter-process latency and throughput: SDK vs raw iceoryx2 vs Unix socket.
    Ipc(IpcArgs),
}

#[derive(Args)]
pub struct IpcArgs {
    /// Payload sizes (suffixes K and M are powers of 1024).
    #[arg(long, value_delimiter = ',', default_value = "1K,64K,1M,4M,16M")]
    sizes: Vec<String>,
    /// Messages timed per size and transport (after warm-up), over all rounds.
    #[arg(long, default_value_t = 500)]
    count: u64,
    /// Turns the transports take per size; each turn times count / rounds messages.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    rounds: u64,
    #[arg(long, value_enum, default_value_t = Wake::Waitset)]
    wake: Wake,
    /// Transports to run.
    #[arg(long, value_delimiter = ',', default_value = "sdk,raw,uds")]
    transports: Vec<Transport>,
    /// Write one JSON record per transport and size here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The interpreter of the Python transports, with the gradeflow package installed
    /// (default: `$GRADEFLOW_PYTHON`, else `$VIRTUAL_ENV/bin/python`, else `python3`).
    #[arg(long)]
    python: Option<PathBuf>,
    /// The dora CLI of the dora-python transport (default: `dora` on PATH); its peers run
    /// on the `python` beside it.
    #[arg(long)]
    dora: Option<PathBuf>,
    /// The dora peer's files.
    #[arg(long, default_value = "tools/bench/dora")]
    dora_dir: PathBuf,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize, Debug)]
pub enum Wake {
    /// Receivers sleep on an iceoryx2 WaitSet (socket: a blocking read).
    Waitset,
    /// Receivers busy-poll (socket: still a blocking read).
    Spin,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize, Debug)]
pub enum Transport {
    /// The gradeflow node SDK (Output::publish → Inputs::recv).
    Sdk,
    /// iceoryx2 publish-subscribe + event, used directly.
    Raw,
    /// A Unix domain stream socket: the copying baseline.
    Uds,
    /// Python to Python through the gradeflow package (`python -m gradeflow.bench_peer`).
    Python,
    /// Python to Python through dora-rs 1.1's Python API (`tools/bench/dora`, `dora run`).
    DoraPython,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::Sdk => "gradeflow-sdk",
            Transport::Raw => "iceoryx2-raw",
            Transport::Uds => "unix-socket",
            Transport::Python => "python-sdk",
            Transport::DoraPython => "dora-python",
        }
    }
}

#[derive(Args, Clone)]
pub struct PeerArgs {
    #[arg(long, value_enum)]
    role: Role,
    #[arg(long, value_enum)]
    transport: Transport,
    #[arg(long)]
    bytes: usize,
    #[arg(long)]
    count: u64,
    #[arg(long)]
    warmup: u64,
    #[arg(long)]
    burst: u64,
    #[arg(long)]
    period_us: u64,
    #[arg(long, value_enum)]
    wake: Wake,
    /// Graph file (sdk), service name (raw) or socket path (uds).
    #[arg(long)]
    endpoint: String,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum, Debug)]
enum Role {
    Tx,
    Rx,
}

/// What a receiver reports back on stdout.
#[derive(Serialize, Deserialize)]
pub struct PeerResult {
    latencies_ns: Vec<u64>,
    burst_msgs_per_s: f64,
}

#[derive(Serialize)]
struct Record {
    transport: &'static str,
    bytes: usize,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    msgs_per_s: f64,
}

pub fn run(cmd: BenchCmd) -> Result<ExitCode> {
    let args = match cmd {
        BenchCmd::Ipc(args) => args,
        BenchCmd::Bridge(args) => return crate::bench_bridge::run(args),
    };
    let sizes: Vec<usize> = args
        .sizes
        .iter()
        .map(|s| parse_size(s))
        .collect::<Result<_>>()?;
    let dir = tempdir()?;
    println!("gradeflow bench ipc — {}", machine());
    let per_round = args.count.div_ceil(args.rounds);
    println!(
        "wake-up: {:?}; {} timed messages per size and transport after warm-up, in {} interleaved rounds\n",
        args.wake,
        per_round * args.rounds,
        args.rounds
    );
    println!(
        "{:<14} {:>10} {:>9} {:>9} {:>9} {:>11}",
        "transport", "bytes", "p50_us", "p99_us", "max_us", "msgs_per_s"
    );
    let mut records = vec![];
    for &bytes in &sizes {
        let mut pooled: Vec<(Vec<u64>, Vec<f64>)> = vec![Default::default(); args.transports.len()];
        for round in 0..args.rounds {
            for (i, &t) in args.transports.iter().enumerate() {
                let result = measure(t, bytes, per_round, round, &args, &dir)
                    .with_context(|| format!("{} at {bytes} bytes", t.name()))?;
                pooled[i].0.extend(result.latencies_ns);
                pooled[i].1.push(result.burst_msgs_per_s);
            }
        }
        for (&t, (lat, bursts)) in args.transports.iter().zip(pooled) {
            let r = record(t, bytes, lat, bursts)?;
            println!(
                "{:<14} {:>10} {:>9.1} {:>9.1} {:>9.1} {:>11.0}",
                r.transport, r.bytes, r.p50_us, r.p99_us, r.max_us, r.msgs_per_s
            );
            records.push(r);
        }
        print_ratios(&records, bytes);
    }
    let _ = std::fs::remove_dir_all(&dir);
    if let Some(path) = args.json {
        std::fs::write(&path, serde_json::to_string_pretty(&records)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn print_ratios(records: &[Record], bytes: usize) {
    let p50 = |t: Transport| {
        records
            .iter()
            .find(|r| r.bytes == bytes && r.transport == t.name())
            .map(|r| r.p50_us)
    };
    let mut parts = vec![];
    if let (Some(s), Some(r)) = (p50(Transport::Sdk), p50(Transport::Raw)) {
        parts.push(format!("sdk/raw p50 = {:.2}×", s / r));
    }
    if let (Some(s), Some(u)) = (p50(Transport::Sdk), p50(Transport::Uds)) {
        parts.push(format!("socket/sdk p50 = {:.1}×", u / s));
    }
    if let (Some(s), Some(p)) = (p50(Transport::Sdk), p50(Transport::Python)) {
        parts.push(format!("python/sdk p50 = {:.2}×", p / s));
    }
    if let (Some(p), Some(d)) = (p50(Transport::Python), p50(Transport::DoraPython)) {
        parts.push(format!("dora-python/python p50 = {:.1}×", d / p));
    }
    if !parts.is_empty() {
        println!("{:>14} {}", "", parts.join(", "));
    }
}

/// One turn of transport `t`: `count` timed messages of `bytes` between two new processes.
fn measure(
    t: Transport,
    bytes: usize,
    count: u64,
    round: u64,
    args: &IpcArgs,
    dir: &Path,
) -> Result<PeerResult> {
    let tag = format!("{}-{}-{bytes}-{round}", std::process::id(), t.name());
    // Large frames at a lower rate so each one is delivered before the next is produced.
    let period_us = (bytes as u64 / 1024).clamp(1000, 20_000);
    let burst = (256 * 1024 * 1024 / bytes as u64).clamp(32, 2000);
    let endpoint = match t {
        Transport::Sdk | Transport::Python => {
            let path = dir.join(format!("{tag}.toml"));
            std::fs::write(&path, bench_graph(&tag, bytes, args.wake))?;
            path.display().to_string()
        }
        Transport::Raw => format!("gradeflow-bench/{tag}"),
        Transport::Uds => dir.join(format!("{tag}.sock")).display().to_string(),
        // A dora turn is a dataflow that `dora run` starts, not a pair of peers.
        Transport::DoraPython => {
            let dora = crate::bench_dora::Dora::find(args.dora.as_deref(), &args.dora_dir)?;
            return dora.measure(bytes, (count, WARMUP, burst, period_us), dir, &tag);
        }
    };
    let peer = |role: &str| -> Result<std::process::Child> {
        let mut cmd = match t {
            // The wake-up mode is the bench graph's, which the Python SDK reads too.
            Transport::Python => {
                let mut cmd = Command::new(python(args)?);
                cmd.args(["-m", "gradeflow.bench_peer"]);
                cmd
            }
            _ => {
                let mut cmd = Command::new(std::env::current_exe()?);
                cmd.args(["bench-peer", "--transport"])
                    .arg(format!("{t:?}").to_lowercase())
                    .arg("--wake")
                    .arg(format!("{:?}", args.wake).to_lowercase());
                cmd
            }
        };
        cmd.args(["--role", role])
            .args(["--bytes", &bytes.to_string(), "--count", &count.to_string()])
            .args([
                "--warmup",
                &WARMUP.to_string(),
                "--burst",
                &burst.to_string(),
            ])
            .args(["--period-us", &period_us.to_string()])
            .args(["--endpoint", &endpoint])
            .stdout(Stdio::piped())
            .spawn()
            .context("cannot start bench peer")
    };
    let rx = peer("rx")?;
    let mut tx = peer("tx")?;
    let out = rx.wait_with_output()?;
    let tx_status = tx.wait()?;
    if !out.status.success() || !tx_status.success() {
        bail!("bench peer failed (rx {}, tx {tx_status})", out.status);
    }
    serde_json::from_slice(&out.stdout).context("bad peer output")
}

/// The interpreter of the Python transports.
fn python(args: &IpcArgs) -> Result<PathBuf> {
    match &args.python {
        Some(p) => Ok(p.clone()),
        None => gradeflow_core::graph::exec::default_python().map_err(anyhow::Error::msg),
    }
}

/// Messages sent before the timed ones, while the receiver settles.
const WARMUP: u64 = 20;

/// Latency quantiles of the pooled samples; throughput is the median round's burst.
fn record(t: Transport, bytes: usize, mut lat: Vec<u64>, mut bursts: Vec<f64>) -> Result<Record> {
    if lat.is_empty() {
        bail!("{} at {bytes} bytes: no messages received", t.name());
    }
    lat.sort_unstable();
    bursts.sort_by(f64::total_cmp);
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    Ok(Record {
        transport: t.name(),
        bytes,
        p50_us: q(0.50),
        p99_us: q(0.99),
        max_us: *lat.last().expect("non-empty") as f64 / 1e3,
        msgs_per_s: bursts[bursts.len() / 2],
    })
}

fn bench_graph(tag: &str, bytes: usize, wake: Wake) -> String {
    let wake = match wake {
        Wake::Waitset => "waitset",
        Wake::Spin => "spin",
    };
    format!(
        r#"[graph]
name = "bench-{tag}"

[[node]]
id = "tx"
exec = "unused"
contract = false
[node.outputs.data]
dtype = "u8"
shape = [{bytes}]

[[node]]
id = "rx"
exec = "unused"
contract = false
wake = "{wake}"
[node.inputs.data]
from = "tx/data"
queue = 4
"#
    )
}

/// One side of a measurement. The sender sends `warmup + count` paced messages, then
/// `burst` back-to-back ones (lossless, so the receiver's rate is the throughput).
pub fn peer(a: PeerArgs) -> Result<ExitCode> {
    match (a.transport, a.role) {
        (Transport::Sdk, Role::Tx) => sdk_tx(&a)?,
        (Transport::Sdk, Role::Rx) => emit(sdk_rx(&a)?)?,
        (Transport::Raw, Role::Tx) => raw_tx(&a)?,
        (Transport::Raw, Role::Rx) => emit(raw_rx(&a)?)?,
        (Transport::Uds, Role::Tx) => uds_tx(&a)?,
        (Transport::Uds, Role::Rx) => emit(uds_rx(&a)?)?,
        (Transport::Python | Transport::DoraPython, _) => {
            bail!("the Python transports' peers are Python scripts, not bench-peer")
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn emit(r: PeerResult) -> Result<()> {
    println!("{}", serde_json::to_string(&r)?);
    Ok(())
}

/// Send schedule shared by all transports: `(frame id, pause before it)`.
fn schedule(a: &PeerArgs) -> impl Iterator<Item = (u64, Duration)> + '_ {
    let paced = (0..a.warmup + a.count).map(|i| (i, Duration::from_micros(a.period_us)));
    let burst = (0..a.burst).map(|i| (a.warmup + a.count + i, Duration::ZERO));
    paced.chain(burst)
}

/// Collects receipts: latencies of the timed messages and the burst's rate.
struct Collector<'a> {
    a: &'a PeerArgs,
    lat: Vec<u64>,
    burst_start: Option<Instant>,
    burst_seen: u64,
}

impl<'a> Collector<'a> {
    fn new(a: &'a PeerArgs) -> Self {
        Collector {
            a,
            lat: Vec::with_capacity(a.count as usize),
            burst_start: None,
            burst_seen: 0,
        }
    }

    /// Record a message; returns true once the last one has arrived.
    fn record(&mut self, frame_id: u64, pub_time_ns: u64, recv_ns: u64) -> bool {
        let paced = self.a.warmup + self.a.count;
        if frame_id >= self.a.warmup && frame_id < paced {
            self.lat.push(recv_ns.saturating_sub(pub_time_ns));
        }
        if frame_id >= paced {
            self.burst_start.get_or_insert_with(Instant::now);
            self.burst_seen += 1;
        }
        frame_id + 1 >= paced + self.a.burst
    }

    fn finish(self) -> PeerResult {
        let secs = self.burst_start.map_or(0.0, |t| t.elapsed().as_secs_f64());
        PeerResult {
            latencies_ns: self.lat,
            burst_msgs_per_s: if secs > 0.0 {
                (self.burst_seen - 1) as f64 / secs
            } else {
                0.0
            },
        }
    }
}

fn sdk_context(a: &PeerArgs, id: &str) -> Result<NodeContext> {
    let graph = Graph::load(&a.endpoint)?;
    let contract = Contract::new("bench", "bench peer")
        .input(PortContract::new("data").optional())
        .output(PortContract::new("data").optional());
    Ok(NodeContext::new(graph, id, contract, 0, None, vec![])?)
}

fn sdk_tx(a: &PeerArgs) -> Result<()> {
    let ctx = sdk_context(a, "tx")?;
    let out = ctx.output("data")?;
    for (i, pause) in schedule(a) {
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
        let meta = FrameMeta::acquired_now(i);
        out.publish(meta, &[a.bytes as u64], |buf| buf.fill(i as u8))?;
    }
    out.finish()?;
    Ok(())
}

fn sdk_rx(a: &PeerArgs) -> Result<PeerResult> {
    let ctx = sdk_context(a, "rx")?;
    let mut inputs = ctx.inputs()?;
    let mut c = Collector::new(a);
    while let Some(set) = inputs.recv()? {
        let now = now_ns();
        let h = set.get("data")?.header();
        if c.record(h.frame_id, h.pub_time_ns, now) {
            break;
        }
    }
    let result = c.finish();
    // Read on to the sender's end of stream, which acknowledges it and lets the sender exit.
    while inputs.recv()?.is_some() {}
    Ok(result)
}

type RawService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], TensorHeader>;

fn raw_services(
    a: &PeerArgs,
    node: &iceoryx2::node::Node<Ipc>,
) -> Result<(
    RawService,
    iceoryx2::service::port_factory::event::PortFactory<Ipc>,
)> {
    let name = ServiceName::new(&a.endpoint).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let data = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<TensorHeader>()
        .payload_alignment(Alignment::new(PAYLOAD_ALIGN).expect("power of two"))
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(4)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(1)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let event = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok((data, event))
}

fn raw_node(role: &str) -> Result<iceoryx2::node::Node<Ipc>> {
    transport::quiet_iceoryx2();
    Ok(transport::create_iox_node(&format!(
        "gradeflow-bench-{role}-{}",
        std::process::id()
    ))?)
}

fn raw_tx(a: &PeerArgs) -> Result<()> {
    use iceoryx2::service::port_factory::PortFactory;
    let node = raw_node("tx")?;
    let (data, event) = raw_services(a, &node)?;
    let publisher = data
        .publisher_builder()
        .initial_max_slice_len(a.bytes)
        .allocation_strategy(AllocationStrategy::Static)
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let notifier = event
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    while data.dynamic_config().number_of_subscribers() < 1 {
        std::thread::sleep(Duration::from_millis(1));
    }
    let header = TensorHeader::new(DType::U8, &[a.bytes as u64]).expect("rank 1");
    for (i, pause) in schedule(a) {
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
        let sample = publisher
            .loan_slice_uninit(a.bytes)
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        // SAFETY: u8 has no invalid bit patterns; the payload is filled right away.
        let mut sample = unsafe { sample.assume_init() };
        sample.payload_mut().fill(i as u8);
        *sample.user_header_mut() = TensorHeader {
            frame_id: i,
            pub_time_ns: now_ns(),
            ..header
        };
        sample.send().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        notifier.notify().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    }
    Ok(())
}

fn raw_rx(a: &PeerArgs) -> Result<PeerResult> {
    let node = raw_node("rx")?;
    let (data, event) = raw_services(a, &node)?;
    let subscriber = data
        .subscriber_builder()
        .buffer_size(4)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let listener = event
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let waitset = WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let _guard = waitset
        .attach_notification(&listener)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut c = Collector::new(a);
    loop {
        while let Some(s) = subscriber.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            let now = now_ns();
            let h = s.user_header();
            if c.record(h.frame_id, h.pub_time_ns, now) {
                return Ok(c.finish());
            }
        }
        match a.wake {
            Wake::Spin => std::hint::spin_loop(),
            Wake::Waitset => {
                waitset
                    .wait_and_process_once_with_timeout(
                        |_| CallbackProgression::Continue,
                        Duration::from_secs(5),
                    )
                    .map_err(|e| anyhow::anyhow!("{e:?}"))?;
                let _ = listener.try_wait(|_| {});
            }
        }
    }
}

fn uds_tx(a: &PeerArgs) -> Result<()> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut sock = loop {
        match std::os::unix::net::UnixStream::connect(&a.endpoint) {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => return Err(e).context("cannot connect to the receiver"),
        }
    };
    let mut buf = vec![0u8; a.bytes];
    for (i, pause) in schedule(a) {
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
        buf.fill(i as u8);
        let mut head = [0u8; 16];
        head[..8].copy_from_slice(&i.to_le_bytes());
        head[8..].copy_from_slice(&now_ns().to_le_bytes());
        sock.write_all(&head)?;
        sock.write_all(&buf)?;
    }
    Ok(())
}

fn uds_rx(a: &PeerArgs) -> Result<PeerResult> {
    let _ = std::fs::remove_file(&a.endpoint);
    let listener = std::os::unix::net::UnixListener::bind(&a.endpoint)?;
    let (mut sock, _) = listener.accept()?;
    let mut buf = vec![0u8; a.bytes];
    let mut c = Collector::new(a);
    loop {
        let mut head = [0u8; 16];
        sock.read_exact(&mut head)?;
        sock.read_exact(&mut buf)?;
        let now = now_ns();
        let id = u64::from_le_bytes(head[..8].try_into().expect("8 bytes"));
        let t = u64::from_le_bytes(head[8..].try_into().expect("8 bytes"));
        if c.record(id, t, now) {
            return Ok(c.finish());
        }
    }
}

fn parse_size(s: &str) -> Result<usize> {
    let s = s.trim();
    let (num, mult) = match s.chars().last() {
        Some('K' | 'k') => (&s[..s.len() - 1], 1024),
        Some('M' | 'm') => (&s[..s.len() - 1], 1024 * 1024),
        _ => (s, 1),
    };
    let n: usize = num.parse().with_context(|| format!("bad size {s:?}"))?;
    if n == 0 {
        bail!("size must be positive");
    }
    Ok(n * mult)
}

pub fn tempdir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("gradeflow-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// CPU model and core count, so published figures name their machine.
pub fn machine() -> String {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split(':').nth(1))
        .map_or("unknown CPU", str::trim)
        .to_string();
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model}, {cores} cores")
}
