//! `gradeflow bench ipc` and `gradeflow bench peers`: one-way latency and throughput
//! between two processes, for the gradeflow SDK, raw iceoryx2 in the same wake-up mode, a
//! copying Unix-socket baseline, the Python SDK and the peer frameworks (dora-rs, Zenoh's
//! shared memory), all in one run (the driver: `bench_table`).
//!
//! Every transport does the same work per message (`gradeflow_bench_protocol`): the sender
//! fills the whole payload, stamps the time and sends; the receiver takes the time as soon
//! as the message is available to it (for the socket, once every byte has been read: that
//! is its copy).

use crate::bench_dora::Dora;
use crate::bench_table::Plan;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use gradeflow_bench_protocol::{Collector, PeerParams, PeerResult, Role};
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
    /// The same against the peer frameworks: dora-rs 1.1 Rust nodes and Zenoh shared memory.
    Peers(PeersArgs),
}

#[derive(Args)]
pub struct IpcArgs {
    /// Payload sizes (suffixes K and M are powers of 1024).
    #[arg(long, value_delimiter = ',', default_value = "1K,64K,1M,4M,16M")]
    sizes: Vec<String>,
    /// Transports to run.
    #[arg(long, value_delimiter = ',', default_value = "sdk,raw,uds")]
    transports: Vec<Transport>,
    #[command(flatten)]
    table: TableArgs,
}

#[derive(Args)]
pub struct PeersArgs {
    /// Payload sizes (suffixes K and M are powers of 1024).
    #[arg(long, value_delimiter = ',', default_value = "4K,64K,1M,4M,16M")]
    sizes: Vec<String>,
    /// Transports to run.
    #[arg(long, value_delimiter = ',', default_value = "sdk,dora-rust,zenoh-shm")]
    transports: Vec<Transport>,
    #[command(flatten)]
    table: TableArgs,
}

/// What `bench ipc` and `bench peers` share: the run's shape and where the peers are.
#[derive(Args)]
pub struct TableArgs {
    /// Messages timed per size and transport (after warm-up), over all rounds.
    #[arg(long, default_value_t = 500)]
    count: u64,
    /// Turns the transports take per size; each turn times count / rounds messages.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    rounds: u64,
    #[arg(long, value_enum, default_value_t = Wake::Waitset)]
    wake: Wake,
    /// The sender's pause before each timed message, in µs, the same at every size: a
    /// receiver's wake-up slows with the time it slept (raw iceoryx2 at 4 MiB on a 2-vCPU
    /// VM: 39 µs after 1 ms, 88 µs after 16 ms), so sizes compare only at one pause.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    pause_us: u64,
    /// Write one JSON record per transport and size here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The interpreter of the Python transports, with the gradeflow package installed
    /// (default: `$GRADEFLOW_PYTHON`, else `$VIRTUAL_ENV/bin/python`, else `python3`).
    #[arg(long)]
    python: Option<PathBuf>,
    /// The dora CLI of the dora transports (default: `dora` on PATH); the dora-python
    /// peers run on the `python` beside it.
    #[arg(long)]
    dora: Option<PathBuf>,
    /// The dora-python peer's files.
    #[arg(long, default_value = "tools/bench/dora")]
    dora_dir: PathBuf,
    /// The peer frameworks' bench binaries (dora-peer, zenoh-shm-peer), built from
    /// tools/bench/peers.
    #[arg(long, default_value = "target/peers/release")]
    peers_bin: PathBuf,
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
    /// Rust to Rust through dora-rs 1.1 (`dora-node-api`; `tools/bench/peers`, `dora run`).
    DoraRust,
    /// Zenoh 1.10 pub/sub from an SHM provider's buffers (`tools/bench/peers`).
    ZenohShm,
}

impl Transport {
    pub fn name(self) -> &'static str {
        match self {
            Transport::Sdk => "gradeflow-sdk",
            Transport::Raw => "iceoryx2-raw",
            Transport::Uds => "unix-socket",
            Transport::Python => "python-sdk",
            Transport::DoraPython => "dora-python",
            Transport::DoraRust => "dora-rust",
            Transport::ZenohShm => "zenoh-shm",
        }
    }
}

#[derive(Args, Clone)]
pub struct PeerArgs {
    #[command(flatten)]
    params: PeerParams,
    #[arg(long, value_enum)]
    transport: Transport,
    #[arg(long, value_enum)]
    wake: Wake,
    /// Graph file (sdk), service name (raw) or socket path (uds).
    #[arg(long)]
    endpoint: String,
}

/// How each transport's peers are started, found before the first turn so that a missing
/// one fails at once.
pub struct Peers {
    pub wake: Wake,
    python: Option<PathBuf>,
    dora_python: Option<Dora>,
    dora_rust: Option<Dora>,
    zenoh_shm: Option<PathBuf>,
}

/// How to build the peer frameworks' binaries, for the error that finds one missing.
pub const BUILD_PEERS: &str = "build them with `cargo build --release --manifest-path tools/bench/peers/Cargo.toml \
     --target-dir target/peers` (or pass --peers-bin DIR)";

impl Peers {
    fn find(transports: &[Transport], a: &TableArgs) -> Result<Peers> {
        let uses = |t: Transport| transports.contains(&t);
        Ok(Peers {
            wake: a.wake,
            python: if uses(Transport::Python) {
                Some(match &a.python {
                    Some(p) => p.clone(),
                    None => {
                        gradeflow_core::graph::exec::default_python().map_err(anyhow::Error::msg)?
                    }
                })
            } else {
                None
            },
            dora_python: uses(Transport::DoraPython)
                .then(|| Dora::python(a.dora.as_deref(), &a.dora_dir))
                .transpose()?,
            dora_rust: uses(Transport::DoraRust)
                .then(|| Dora::rust(a.dora.as_deref(), &a.peers_bin))
                .transpose()?,
            zenoh_shm: uses(Transport::ZenohShm)
                .then(|| peer_binary(&a.peers_bin, "zenoh-shm-peer"))
                .transpose()?,
        })
    }
}

/// `dir/name`, absolute, or an error saying how to build it.
pub fn peer_binary(dir: &Path, name: &str) -> Result<PathBuf> {
    let path = dir.join(name);
    if !path.is_file() {
        bail!("no peer binary {}: {BUILD_PEERS}", path.display());
    }
    Ok(std::fs::canonicalize(&path)?)
}

pub fn run(cmd: BenchCmd) -> Result<ExitCode> {
    let (title, sizes, transports, table) = match cmd {
        BenchCmd::Ipc(a) => ("ipc", a.sizes, a.transports, a.table),
        BenchCmd::Peers(a) => ("peers", a.sizes, a.transports, a.table),
        BenchCmd::Bridge(args) => return crate::bench_bridge::run(args),
    };
    let sizes: Vec<usize> = sizes.iter().map(|s| parse_size(s)).collect::<Result<_>>()?;
    let peers = Peers::find(&transports, &table)?;
    let plan = Plan {
        title,
        sizes: &sizes,
        transports: &transports,
        count: table.count,
        rounds: table.rounds,
        pause_us: table.pause_us,
        json: table.json.as_deref(),
    };
    crate::bench_table::run(&plan, &peers)?;
    Ok(ExitCode::SUCCESS)
}

/// One turn of transport `t`: `p.count` timed messages of `p.bytes` between two new
/// processes; `tag` names the turn's files and services.
pub fn measure(
    t: Transport,
    p: &PeerParams,
    peers: &Peers,
    dir: &Path,
    tag: &str,
) -> Result<PeerResult> {
    let found = "found before the first turn";
    // A dora turn is a dataflow that `dora run` starts, not a pair of peers.
    match t {
        Transport::DoraPython => {
            return peers
                .dora_python
                .as_ref()
                .expect(found)
                .measure(p, dir, tag);
        }
        Transport::DoraRust => return peers.dora_rust.as_ref().expect(found).measure(p, dir, tag),
        _ => {}
    }
    let endpoint = match t {
        Transport::Sdk | Transport::Python => {
            let path = dir.join(format!("{tag}.toml"));
            std::fs::write(&path, bench_graph(tag, p.bytes, peers.wake))?;
            path.display().to_string()
        }
        Transport::Raw => format!("gradeflow-bench/{tag}"),
        Transport::Uds => dir.join(format!("{tag}.sock")).display().to_string(),
        Transport::ZenohShm => format!("tcp/127.0.0.1:{}", crate::bench_bridge::free_port()?),
        Transport::DoraPython | Transport::DoraRust => unreachable!("returned above"),
    };
    let peer = |role: Role| -> Result<std::process::Child> {
        let mut cmd = match t {
            // The wake-up mode is the bench graph's, which the Python SDK reads too.
            Transport::Python => {
                let mut cmd = Command::new(peers.python.as_ref().expect(found));
                cmd.args(["-m", "gradeflow.bench_peer"]);
                cmd
            }
            Transport::ZenohShm => {
                let mut cmd = Command::new(peers.zenoh_shm.as_ref().expect(found));
                cmd.args(["--key", &format!("gradeflow-bench/{tag}")]);
                cmd
            }
            _ => {
                let mut cmd = Command::new(std::env::current_exe()?);
                cmd.args(["bench-peer", "--transport"])
                    .arg(format!("{t:?}").to_lowercase())
                    .arg("--wake")
                    .arg(format!("{:?}", peers.wake).to_lowercase());
                cmd
            }
        };
        cmd.args(p.with_role(role).to_args())
            .args(["--endpoint", &endpoint])
            .stdout(Stdio::piped())
            .spawn()
            .context("cannot start bench peer")
    };
    let rx = peer(Role::Rx)?;
    let mut tx = peer(Role::Tx)?;
    let out = rx.wait_with_output()?;
    let tx_status = tx.wait()?;
    if !out.status.success() || !tx_status.success() {
        bail!("bench peer failed (rx {}, tx {tx_status})", out.status);
    }
    serde_json::from_slice(&out.stdout).context("bad peer output")
}

/// Messages sent before the timed ones, while the receiver settles.
pub const WARMUP: u64 = 20;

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

/// One side of a measurement of gradeflow's own transports.
pub fn peer(a: PeerArgs) -> Result<ExitCode> {
    match (a.transport, a.params.role) {
        (Transport::Sdk, Role::Tx) => sdk_tx(&a)?,
        (Transport::Sdk, Role::Rx) => sdk_rx(&a)?.emit()?,
        (Transport::Raw, Role::Tx) => raw_tx(&a)?,
        (Transport::Raw, Role::Rx) => raw_rx(&a)?.emit()?,
        (Transport::Uds, Role::Tx) => uds_tx(&a)?,
        (Transport::Uds, Role::Rx) => uds_rx(&a)?.emit()?,
        (t, _) => bail!(
            "{}'s peers are not bench-peer but its own programs",
            t.name()
        ),
    }
    Ok(ExitCode::SUCCESS)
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
    for (i, pause) in a.params.schedule() {
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
        let meta = FrameMeta::acquired_now(i);
        out.publish(meta, &[a.params.bytes as u64], |buf| buf.fill(i as u8))?;
    }
    out.finish()?;
    Ok(())
}

fn sdk_rx(a: &PeerArgs) -> Result<PeerResult> {
    let ctx = sdk_context(a, "rx")?;
    let mut inputs = ctx.inputs()?;
    let mut c = Collector::new(&a.params);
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
        .initial_max_slice_len(a.params.bytes)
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
    let header = TensorHeader::new(DType::U8, &[a.params.bytes as u64]).expect("rank 1");
    for (i, pause) in a.params.schedule() {
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
        let sample = publisher
            .loan_slice_uninit(a.params.bytes)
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
    let mut c = Collector::new(&a.params);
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
    let mut buf = vec![0u8; a.params.bytes];
    for (i, pause) in a.params.schedule() {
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
    let mut buf = vec![0u8; a.params.bytes];
    let mut c = Collector::new(&a.params);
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
