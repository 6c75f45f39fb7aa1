//! The node SDK: what a node author writes against.
//!
//! ```no_run
//! use gradeflow_core::prelude::*;
//!
//! fn main() -> std::process::ExitCode {
//!     let contract = Contract::new("scale", "multiplies an f32 tensor")
//!         .param(ParamContract::float("factor").default(2.0))
//!         .input(PortContract::new("in").dtype(DType::F32))
//!         .output(PortContract::new("out").same_as("in"));
//!     run_node(contract, |ctx| {
//!         let factor: f32 = ctx.param("factor")?;
//!         let out = ctx.output("out")?;
//!         let mut inputs = ctx.inputs()?;
//!         while let Some(set) = inputs.recv()? {
//!             let x = set.get("in")?;
//!             let src = x.as_slice::<f32>()?;
//!             out.publish_typed::<f32>(set.meta(), x.shape(), |dst| {
//!                 for (d, s) in dst.iter_mut().zip(src) { *d = s * factor; }
//!             })?;
//!         }
//!         Ok(())
//!     })
//! }
//! ```
//!
//! A node is started by the supervisor, or by hand for debugging:
//! `my-node --graph graph.toml --node scale`.

use crate::align::{Aligned, Aligner, Drops, InputPolicy};
use crate::contract::Contract;
use crate::counters::{Counters, InputCount, OutputCount};
use crate::entry::NodeEntry;
use crate::error::{Error, Result};
use crate::graph::{
    Dim, Graph, InputTable, NodeSpec, OutputSpec, Overflow, WakeMode, check, split_port,
};
use crate::stats::{Latency, NodeStats};
use crate::tensor::{DType, Element, TensorHeader, flags, now_ns};
use crate::transport::{self, ConsumerPort, EdgeConfig, Ipc, ProducerPort};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::waitset::WaitSetRunResult;
use serde::de::DeserializeOwned;
use std::cell::RefCell;
use std::process::ExitCode;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Environment the supervisor passes to every node.
pub mod env {
    pub const GRAPH: &str = "GRADEFLOW_GRAPH";
    pub const NODE: &str = "GRADEFLOW_NODE";
    pub const EPOCH: &str = "GRADEFLOW_EPOCH";
    pub const MAX_FRAMES: &str = "GRADEFLOW_MAX_FRAMES";
    pub const SUPERVISED: &str = "GRADEFLOW_SUPERVISED";
    /// The host of a multi-host graph this node runs on.
    pub const HOST: &str = "GRADEFLOW_HOST";
    /// The node's frame accounting file ([`crate::counters`]).
    pub const COUNTERS: &str = "GRADEFLOW_COUNTERS";
    /// The graph's delivery profile the run applies ([`crate::graph::Graph::with_profile`]).
    pub const PROFILE: &str = "GRADEFLOW_PROFILE";
}

const STATS_INTERVAL: Duration = Duration::from_millis(200);
/// How often a new producer repeats its hello while consumers connect.
const HELLO_INTERVAL: Duration = Duration::from_millis(5);
/// How long a finished producer waits for its consumers to acknowledge end-of-stream.
const EOS_ACK_TIMEOUT: Duration = Duration::from_secs(3);
/// How long a node stays after its last statistics record, so the supervisor (polling
/// every 20 ms) has connected to it before the publisher goes away.
const STATS_LINGER: Duration = Duration::from_millis(60);
/// How long a producer waits for its consumers before the first frame.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

static STOP: AtomicBool = AtomicBool::new(false);

/// Whether SIGINT or SIGTERM was received. iceoryx2's handler reports a signal once, so the
/// answer is latched here for every caller.
pub fn stop_requested() -> bool {
    if !STOP.load(Ordering::Relaxed)
        && iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
    {
        STOP.store(true, Ordering::Relaxed);
    }
    STOP.load(Ordering::Relaxed)
}

fn latch_stop() {
    STOP.store(true, Ordering::Relaxed);
}

/// Metadata that travels with a frame through the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameMeta {
    pub frame_id: u64,
    pub acq_time_ns: u64,
    pub flags: u32,
}

impl FrameMeta {
    /// A new source frame acquired now.
    pub fn acquired_now(frame_id: u64) -> FrameMeta {
        FrameMeta {
            frame_id,
            acq_time_ns: now_ns(),
            flags: 0,
        }
    }
}

/// State shared by a node's context, inputs and outputs.
struct Shared {
    stats: RefCell<NodeStats>,
    latency: RefCell<Latency>,
    out_counts: RefCell<Vec<u64>>,
    stats_pub: Publisher<Ipc, NodeStats, ()>,
    last_stats: RefCell<Instant>,
    backpressure_drops: Arc<AtomicU64>,
    counters: Arc<Counters>,
}

impl Shared {
    fn record_frame(&self, latency_ns: Option<u64>) {
        let now = now_ns();
        let mut s = self.stats.borrow_mut();
        if s.first_frame_ns == 0 {
            s.first_frame_ns = now;
        }
        s.last_frame_ns = now;
        if let Some(l) = latency_ns {
            self.latency.borrow_mut().record(l);
        }
    }

    /// Count what alignment discarded, per input (`ports[i]` is input i's counter block).
    fn add_drops(&self, per_input: &[Drops], ports: &[InputPort]) {
        let mut s = self.stats.borrow_mut();
        for (d, port) in per_input.iter().zip(ports) {
            s.dropped_stale += d.stale;
            s.dropped_unmatched += d.unmatched;
            s.dropped_expired += d.expired;
            self.counters
                .add_input(port.counter, InputCount::Stale, d.stale);
            self.counters
                .add_input(port.counter, InputCount::Unmatched, d.unmatched);
            self.counters
                .add_input(port.counter, InputCount::Expired, d.expired);
        }
    }

    fn maybe_publish(&self) {
        if self.last_stats.borrow().elapsed() >= STATS_INTERVAL {
            self.publish();
        }
    }

    fn publish(&self) {
        *self.last_stats.borrow_mut() = Instant::now();
        let mut s = *self.stats.borrow();
        s.frames_out = self.out_counts.borrow().iter().copied().max().unwrap_or(0);
        s.dropped_backpressure = self.backpressure_drops.load(Ordering::Relaxed);
        self.latency.borrow().fill(&mut s);
        if let Err(e) = self.stats_pub.send_copy(s) {
            tracing::debug!("cannot publish stats: {e:?}");
        }
    }
}

/// Everything a running node needs: its graph entry, params, ports and statistics.
pub struct NodeContext {
    graph: Graph,
    index: usize,
    contract: Contract,
    epoch: u32,
    frame_limit: Option<u64>,
    args: Vec<String>,
    iox: iceoryx2::node::Node<Ipc>,
    shared: Rc<Shared>,
    outputs: RefCell<Vec<Rc<OutputInner>>>,
}

/// Run a node: answers `--contract`, parses `--graph/--node`, sets up logging, runs `body`,
/// sends end-of-stream on success and maps errors to a non-zero exit code.
pub fn run_node(contract: Contract, body: impl FnOnce(&mut NodeContext) -> Result<()>) -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--contract") {
        match serde_json::to_string_pretty(&contract) {
            Ok(json) => {
                println!("{json}");
                return ExitCode::SUCCESS;
            }
            Err(e) => {
                eprintln!("cannot serialise contract: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!(
            "{} — {}\n\nusage: {} --graph GRAPH.toml --node ID [--host HOST] [node args]\n       {} --contract",
            contract.kind, contract.summary, contract.kind, contract.kind
        );
        return ExitCode::SUCCESS;
    }
    crate::logging::init();
    let mut ctx = match NodeContext::from_args(contract, args) {
        Ok(ctx) => ctx,
        Err(e) => {
            tracing::error!("{e}");
            // Before the node runs, only the transport can fail in a way a restart mends:
            // a missing or bad graph, node id or param is the configuration's.
            return match e {
                Error::Transport { .. } | Error::Io(_) => ExitCode::FAILURE,
                _ => ExitCode::from(crate::error::EXIT_CONFIG),
            };
        }
    };
    let result = body(&mut ctx);
    match result {
        Ok(()) => {
            ctx.finish();
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ctx.shared.publish();
            std::thread::sleep(STATS_LINGER);
            exit_code(&e)
        }
    }
}

/// [`EXIT_CONFIG`](crate::error::EXIT_CONFIG) for configuration errors, which the
/// supervisor never restarts; 1 for everything else.
fn exit_code(e: &Error) -> ExitCode {
    if e.is_configuration() {
        ExitCode::from(crate::error::EXIT_CONFIG)
    } else {
        ExitCode::FAILURE
    }
}

impl NodeContext {
    fn from_args(contract: Contract, args: Vec<String>) -> Result<NodeContext> {
        let mut graph_path = std::env::var(env::GRAPH).ok();
        let mut node_id = std::env::var(env::NODE).ok();
        let mut host = std::env::var(env::HOST).ok();
        let mut rest = vec![];
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "--graph" => graph_path = it.next(),
                "--node" => node_id = it.next(),
                "--host" => host = it.next(),
                _ => rest.push(a),
            }
        }
        let graph_path = graph_path.ok_or_else(|| {
            Error::Usage(format!(
                "no graph file: pass --graph FILE or set {}",
                env::GRAPH
            ))
        })?;
        let node_id = node_id.ok_or_else(|| {
            Error::Usage(format!("no node id: pass --node ID or set {}", env::NODE))
        })?;
        let epoch = parse_env(env::EPOCH)?.unwrap_or(0);
        let frame_limit = parse_env(env::MAX_FRAMES)?;
        let mut graph = Graph::load(graph_path)?;
        if let Ok(profile) = std::env::var(env::PROFILE) {
            graph = graph.with_profile(&profile).map_err(Error::Usage)?;
        }
        let graph = graph.view_for(host.as_deref()).map_err(Error::Usage)?;
        NodeContext::new(graph, &node_id, contract, epoch, frame_limit, rest)
    }

    /// Set up a node of `graph` in this process (what [`run_node`] does after parsing args).
    pub fn new(
        graph: Graph,
        node_id: &str,
        contract: Contract,
        epoch: u32,
        frame_limit: Option<u64>,
        args: Vec<String>,
    ) -> Result<NodeContext> {
        let index = graph
            .nodes()
            .position(|n| *n.id == node_id)
            .ok_or_else(|| {
                Error::Usage(format!("graph {:?} has no node {node_id:?}", graph.name()))
            })?;
        // The node refuses a graph entry that does not honour its contract.
        let mut rep = graph.reporter();
        check::check_contract(
            &graph,
            graph.nodes().nth(index).expect("index found"),
            &contract,
            &mut rep,
        );
        if rep.out.has_errors() {
            return Err(Error::Contract(rep.out.to_string()));
        }
        stop_requested(); // installs iceoryx2's signal handler before any work starts
        transport::quiet_iceoryx2();
        let namespace = graph.shm_namespace();
        let iox = transport::create_iox_node(&transport::iox_node_name(&namespace, node_id))?;
        let stats_pub = transport::open_stats_service(&iox, &namespace, node_id)?
            .publisher_builder()
            .create()
            .map_err(|e| Error::transport("cannot create stats publisher", e))?;
        let stats = NodeStats {
            pid: std::process::id(),
            epoch,
            ..NodeStats::default()
        };
        let spec = graph.nodes().nth(index).expect("index found");
        let (inputs, outputs) = (spec.inputs.len(), spec.outputs.len());
        let counters = match std::env::var_os(env::COUNTERS) {
            Some(path) => Counters::open(std::path::Path::new(&path), inputs, outputs)?,
            None => Counters::in_memory(inputs, outputs),
        };
        let shared = Rc::new(Shared {
            stats: RefCell::new(stats),
            latency: RefCell::new(Latency::default()),
            out_counts: RefCell::new(vec![]),
            stats_pub,
            last_stats: RefCell::new(Instant::now()),
            backpressure_drops: Arc::new(AtomicU64::new(0)),
            counters: Arc::new(counters),
        });
        shared.publish();
        Ok(NodeContext {
            graph,
            index,
            contract,
            epoch,
            frame_limit,
            args,
            iox,
            shared,
            outputs: RefCell::new(vec![]),
        })
    }

    pub fn id(&self) -> &str {
        &self.spec().id
    }

    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    pub fn spec(&self) -> &NodeSpec {
        self.graph
            .nodes()
            .nth(self.index)
            .expect("index checked at start")
    }

    /// This node's graph entry with its contract, as a validation hook reads it.
    pub fn entry(&self) -> NodeEntry<'_> {
        NodeEntry::new(&self.graph, self.spec(), &self.contract)
    }

    /// The declared output that input `name` is connected to (`None` when unconnected), so
    /// a node can check what it will receive against its model before the first frame.
    pub fn upstream(&self, name: &str) -> Option<&OutputSpec> {
        self.entry().upstream(name)
    }

    /// Refuse to start unless this node's output `name` is declared exactly `want`.
    pub fn expect_output_shape(&self, name: &str, want: &[usize]) -> Result<()> {
        Ok(self.entry().expect_output_shape(name, want)?)
    }

    /// Arguments from the graph's `args` (and the command line) not consumed by the SDK.
    pub fn args(&self) -> &[String] {
        &self.args
    }

    /// Restart epoch of this process (0 on first start).
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// `--frames N` of the supervisor: how many frames a source may emit.
    pub fn frame_limit(&self) -> Option<u64> {
        self.frame_limit
    }

    /// A param from the graph, else the contract's default.
    pub fn param<T: DeserializeOwned>(&self, name: &str) -> Result<T> {
        self.entry().param(name)
    }

    /// Whether the node should keep going (no SIGINT/SIGTERM).
    pub fn running(&self) -> bool {
        self.shared.maybe_publish();
        !stop_requested()
    }

    /// Sleep, waking early on a stop request; returns whether the node should keep going.
    pub fn sleep(&self, d: Duration) -> bool {
        let until = Instant::now() + d;
        loop {
            self.shared.maybe_publish();
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return !stop_requested();
            }
            if self.iox.wait(left.min(STATS_INTERVAL)).is_err() {
                latch_stop();
                return false;
            }
        }
    }

    /// A pacer for sources: yields frame ids at `rate_hz` (0 = as fast as consumers take
    /// them) until stopped or the supervisor's frame limit is reached.
    ///
    /// A restarted source resumes its frame ids after the last frame its predecessor sent,
    /// so consumers pair its frames with its partner sources' again. With a lossless
    /// consumer it goes on from there: back-pressure held its partners back while it was
    /// down, at about the same frame. With only latest-only consumers nothing held them, so
    /// it skips the slots that passed while it was down and keeps the ids its partners give
    /// the same instants.
    pub fn pacer(&self, rate_hz: f64) -> Pacer {
        let period = if rate_hz > 0.0 {
            clock_duration(1.0 / rate_hz)
        } else {
            Duration::ZERO
        };
        let free_running = !period.is_zero() && !self.has_lossless_consumer();
        let frame = match self.resume_point() {
            Some((next, last_acq_ns)) if free_running => {
                let down = now_ns().saturating_sub(last_acq_ns) as f64;
                let slots = (down / period.as_nanos() as f64).round() as u64;
                next - 1 + slots.max(1)
            }
            Some((next, _)) => next,
            None => 0,
        };
        Pacer {
            period,
            next: Instant::now(),
            frame,
        }
    }

    /// The first frame id for a source that numbers its own frames (a live capture): 0 on
    /// a first start, else the one after the last frame an earlier incarnation sent, so
    /// frame ids never go backwards or repeat across restarts.
    pub fn first_frame_id(&self) -> u64 {
        self.resume_point().map_or(0, |(next, _)| next)
    }

    /// Whether any consumer of this node's outputs is lossless (back-pressure).
    fn has_lossless_consumer(&self) -> bool {
        self.spec().outputs.keys().any(|out| {
            self.graph
                .consumers(self.id(), out)
                .iter()
                .any(|c| c.spec.overflow == Overflow::Block)
        })
    }

    /// `(next frame id, acquisition time of the last frame)` that an earlier incarnation of
    /// this node sent, from the run's counters; `None` on a first start.
    fn resume_point(&self) -> Option<(u64, u64)> {
        let snapshot = self.shared.counters.snapshot();
        (0..snapshot.outputs.len())
            .map(|o| {
                (
                    snapshot.output(o, OutputCount::NextFrameId),
                    snapshot.output(o, OutputCount::LastAcqNs),
                )
            })
            .max()
            .filter(|(next, _)| *next > 0)
    }

    /// The next source frame from `pacer`, or `None` when the node should stop.
    pub fn next_frame(&self, pacer: &mut Pacer) -> Option<FrameMeta> {
        if self.frame_limit.is_some_and(|n| pacer.frame >= n) {
            return None;
        }
        let wait = pacer.next.saturating_duration_since(Instant::now());
        if !self.sleep(wait) {
            return None;
        }
        // A late frame does not cause a burst: the schedule restarts from now.
        pacer.next = (pacer.next + pacer.period).max(Instant::now());
        let meta = FrameMeta::acquired_now(pacer.frame);
        pacer.frame += 1;
        Some(meta)
    }

    /// A clock for replaying records stamped `times` (seconds) at `speed` × the recorded
    /// rate (0: as fast as consumers take them), optionally looping with `period` between
    /// passes. A restarted replay resumes after the last record its predecessor sent.
    pub fn replay_clock(
        &self,
        times: Vec<f64>,
        period: f64,
        speed: f64,
        looping: bool,
    ) -> ReplayClock {
        let mut clock = ReplayClock {
            times,
            period,
            speed,
            looping,
            started: Instant::now(),
            pass_offset: 0.0,
            index: 0,
            frame: 0,
        };
        if let Some((next, _)) = self.resume_point()
            && !clock.times.is_empty()
        {
            let len = clock.times.len() as u64;
            let (pass, index) = if looping {
                (next / len, next % len)
            } else {
                (0, next.min(len))
            };
            clock.frame = next;
            clock.index = index as usize;
            let span = clock.times[clock.times.len() - 1] - clock.times[0] + period;
            clock.pass_offset = pass as f64 * span;
            if speed > 0.0 && clock.index < clock.times.len() {
                // The resumed record is due now.
                let at = clock.pass_offset + clock.times[clock.index] - clock.times[0];
                let offset = clock_duration(at.max(0.0) / speed);
                clock.started = Instant::now().checked_sub(offset).unwrap_or(clock.started);
            }
        }
        clock
    }

    /// The next record to replay, `(frame id, index into the recording)`, when it is due;
    /// `None` at the end, on a stop request or at the supervisor's frame limit. Frame ids
    /// keep counting across passes.
    pub fn next_record(&self, clock: &mut ReplayClock) -> Option<(u64, usize)> {
        if clock.times.is_empty() || self.frame_limit.is_some_and(|n| clock.frame >= n) {
            return None;
        }
        if clock.index == clock.times.len() {
            if !clock.looping {
                return None;
            }
            clock.pass_offset += clock.times[clock.times.len() - 1] - clock.times[0] + clock.period;
            clock.index = 0;
        }
        if clock.speed > 0.0 {
            let at = clock.pass_offset + clock.times[clock.index] - clock.times[0];
            let due = clock_duration(at.max(0.0) / clock.speed);
            if !self.sleep(due.saturating_sub(clock.started.elapsed())) {
                return None;
            }
        } else if !self.running() {
            return None;
        }
        let next = (clock.frame, clock.index);
        clock.frame += 1;
        clock.index += 1;
        Some(next)
    }

    pub fn output(&self, name: &str) -> Result<Output> {
        let spec = self
            .spec()
            .outputs
            .get(name)
            .ok_or_else(|| {
                Error::Port(format!(
                    "node {:?} has no output {name:?} in the graph",
                    self.id()
                ))
            })?
            .clone();
        self.open_output(self.id().to_string(), name, spec.into_inner())
    }

    /// Publish on behalf of a node of another host (`port` = `"node/output"`): the output
    /// a multi-host link republishes, under the remote producer's own service, so local
    /// consumers read it as if the producer ran here.
    pub fn remote_output(&self, port: &str) -> Result<Output> {
        let (node, name) =
            split_port(port).ok_or_else(|| Error::Port(format!("{port:?} is not node/output")))?;
        let producer = self.graph.node(node).filter(|n| n.remote).ok_or_else(|| {
            Error::Port(format!(
                "{node:?} is not a node of another host in this host's view of the graph"
            ))
        })?;
        let spec = producer
            .outputs
            .get(name)
            .ok_or_else(|| Error::Port(format!("{port} is not declared")))?
            .clone();
        self.open_output(node.to_string(), name, spec.into_inner())
    }

    /// Count frames this node lost without an iceoryx2 queue noticing: `remote` for frames
    /// lost between hosts, `malformed` for messages rejected on arrival.
    pub fn count_dropped(&self, remote: u64, malformed: u64) {
        let mut s = self.shared.stats.borrow_mut();
        s.dropped_remote += remote;
        s.dropped_malformed += malformed;
    }

    fn open_output(&self, node: String, name: &str, spec: OutputSpec) -> Result<Output> {
        if let Some(existing) = self
            .outputs
            .borrow()
            .iter()
            .find(|o| o.node == node && o.name == name)
        {
            return Ok(Output {
                inner: existing.clone(),
            });
        }
        let config = EdgeConfig::for_output(&self.graph, &node, name)?;
        // This node's own outputs are accounted for in its counters (a link's republished
        // remote outputs are the remote producer's).
        let counter = (node == self.id())
            .then(|| self.spec().outputs.keys().position(|k| k == name))
            .flatten();
        let drops = self.shared.backpressure_drops.clone();
        let counters = self.shared.counters.clone();
        let port = ProducerPort::open(&self.iox, config, move || {
            if stop_requested() {
                drops.fetch_add(1, Ordering::Relaxed);
                if let Some(c) = counter {
                    counters.add_output(c, OutputCount::Backpressure, 1);
                }
                return false;
            }
            // Blocked on a full lossless consumer: yield the core instead of spinning.
            std::thread::sleep(Duration::from_micros(20));
            true
        })?;
        let index = {
            let mut counts = self.shared.out_counts.borrow_mut();
            counts.push(0);
            counts.len() - 1
        };
        let inner = Rc::new(OutputInner {
            node,
            name: name.into(),
            spec,
            port,
            epoch: self.epoch,
            index,
            counter,
            seq: RefCell::new(0),
            connected: RefCell::new(false),
            finished: RefCell::new(false),
            shared: self.shared.clone(),
        });
        self.outputs.borrow_mut().push(inner.clone());
        Ok(Output { inner })
    }

    /// The node's connected inputs, aligned by frame id when there are several.
    pub fn inputs(&self) -> Result<Inputs> {
        self.open_inputs(false)
    }

    /// The node's connected inputs, not aligned: every frame of every input arrives alone
    /// (an [`InputSet`] holding that one input), in arrival order. For nodes that must see
    /// every frame whether or not its partners exist, such as recorders and viewers.
    pub fn inputs_unaligned(&self) -> Result<Inputs> {
        self.open_inputs(true)
    }

    fn open_inputs(&self, unaligned: bool) -> Result<Inputs> {
        let spec = self.spec();
        let mut ports = vec![];
        let mut listeners = vec![];
        for (counter, (name, input)) in spec.inputs.iter().enumerate() {
            let table = &input.0;
            let Some((src, out)) = table.from.as_ref().and_then(|f| split_port(f)) else {
                continue;
            };
            let config = EdgeConfig::for_output(&self.graph, src, out)?;
            let upstream = self
                .graph
                .output(src, out)
                .cloned()
                .ok_or_else(|| Error::Port(format!("{src}/{out} is not declared")))?;
            let index = self
                .graph
                .consumers(src, out)
                .iter()
                .position(|c| *c.node.id == self.id() && c.input == name);
            let ConsumerPort {
                subscriber,
                listener,
                ack,
                ..
            } = ConsumerPort::open(
                &self.iox,
                config.clone(),
                table.queue,
                index,
                table.overflow == Overflow::Block,
            )?;
            listeners.push(listener);
            ports.push(InputPort {
                name: name.clone(),
                table: table.clone(),
                upstream,
                subscriber,
                ack,
                counter,
                last: None,
                rejected_logged: false,
            });
        }
        if ports.is_empty() {
            return Err(Error::Port(format!(
                "node {:?} has no connected inputs",
                self.id()
            )));
        }
        let align = spec.align();
        let policies = ports
            .iter()
            .map(|p| InputPolicy {
                latest: p.table.overflow == Overflow::Latest,
                required: self
                    .contract
                    .inputs
                    .iter()
                    .any(|c| c.name == p.name && c.required),
                max_age: p.table.max_age_ms.map(Duration::from_millis),
            })
            .collect();
        // Keep one borrowed sample in reserve for the set being processed.
        let capacity = ports.iter().map(|p| p.table.queue).max().unwrap_or(1) + 1;
        let waiter = Waiter::try_new(
            WaitOwner {
                waitset: WaitSetBuilder::new()
                    .create::<Ipc>()
                    .map_err(|e| Error::transport("cannot create WaitSet", e))?,
                listeners,
            },
            |owner| {
                owner
                    .listeners
                    .iter()
                    .map(|l| owner.waitset.attach_notification(l))
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .map_err(|e| Error::transport("cannot attach listener to WaitSet", e))
            },
        )?;
        let aligner = if unaligned {
            Aligner::unaligned(ports.len(), capacity)
        } else {
            Aligner::new(
                policies,
                capacity,
                Duration::from_millis(align.timeout_ms),
                align.policy,
            )
        };
        Ok(Inputs {
            aligner,
            ended_reported: vec![false; ports.len()],
            ports,
            waiter,
            wake: spec.wake,
            poll: None,
            shared: self.shared.clone(),
            sink: spec.outputs.is_empty(),
            first_run: self.epoch == 0,
        })
    }

    /// End-of-stream on every output and a last statistics record.
    fn finish(&self) {
        for o in self.outputs.borrow().iter() {
            let output = Output { inner: o.clone() };
            if let Err(e) = output.finish() {
                tracing::warn!("cannot send end-of-stream on {:?}: {e}", o.name);
            }
        }
        self.shared.stats.borrow_mut().finished = 1;
        self.shared.publish();
        std::thread::sleep(STATS_LINGER);
    }
}

/// The longest a pacer or replay clock waits: a source slower than a frame a day is stopped
/// in all but name, and the cap keeps a tiny rate or speed from overflowing the clock.
const MAX_CLOCK_WAIT: Duration = Duration::from_secs(24 * 3600);

/// `secs` as a wait, capped at [`MAX_CLOCK_WAIT`].
fn clock_duration(secs: f64) -> Duration {
    Duration::try_from_secs_f64(secs)
        .unwrap_or(MAX_CLOCK_WAIT)
        .min(MAX_CLOCK_WAIT)
}

fn parse_env<T: std::str::FromStr>(name: &str) -> Result<Option<T>> {
    match std::env::var(name) {
        Ok(v) => v
            .parse()
            .map(Some)
            .map_err(|_| Error::Usage(format!("{name}={v:?} is not a valid number"))),
        Err(_) => Ok(None),
    }
}

pub struct Pacer {
    period: Duration,
    next: Instant,
    frame: u64,
}

/// Paces a recorded session (see [`NodeContext::replay_clock`]).
pub struct ReplayClock {
    /// Recorded times in seconds, non-decreasing, any origin.
    times: Vec<f64>,
    /// Gap between the last record of a pass and the first of the next.
    period: f64,
    speed: f64,
    looping: bool,
    started: Instant,
    /// Recorded time at the start of the current pass, relative to the first record.
    pass_offset: f64,
    index: usize,
    frame: u64,
}

struct OutputInner {
    /// The producing node: this one, or a remote one a link republishes.
    node: String,
    name: String,
    spec: OutputSpec,
    port: ProducerPort,
    epoch: u32,
    index: usize,
    /// This output's block in the node's counters.
    counter: Option<usize>,
    seq: RefCell<u64>,
    connected: RefCell<bool>,
    finished: RefCell<bool>,
    shared: Rc<Shared>,
}

/// A node output: publishes tensors written in place in shared memory.
#[derive(Clone)]
pub struct Output {
    inner: Rc<OutputInner>,
}

impl Output {
    pub fn name(&self) -> &str {
        &self.inner.name
    }

    pub fn spec(&self) -> &OutputSpec {
        &self.inner.spec
    }

    /// Loan a shared-memory sample, let `fill` write the payload in place, and send it.
    /// The buffer holds stale bytes from earlier frames: `fill` must write all of it.
    pub fn publish(
        &self,
        meta: FrameMeta,
        shape: &[u64],
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<()> {
        let o = &*self.inner;
        let bytes = check_shape(&o.name, &o.spec, shape)?;
        if *o.finished.borrow() {
            return Err(Error::Port(format!(
                "output {:?} already sent end-of-stream",
                o.name
            )));
        }
        self.wait_for_consumers()?;
        let mut header = TensorHeader::new(o.spec.dtype, shape)
            .ok_or_else(|| Error::Port(format!("output {:?}: rank above the maximum", o.name)))?;
        header.frame_id = meta.frame_id;
        header.acq_time_ns = meta.acq_time_ns;
        header.flags = meta.flags;
        self.send(header, bytes, fill)?;
        o.shared.out_counts.borrow_mut()[o.index] += 1;
        if let Some(c) = o.counter {
            let counters = &o.shared.counters;
            counters.add_output(c, OutputCount::Published, 1);
            counters.set_output(c, OutputCount::NextFrameId, meta.frame_id + 1);
            counters.set_output(c, OutputCount::LastAcqNs, meta.acq_time_ns);
        }
        let latency = (meta.acq_time_ns > 0).then(|| now_ns().saturating_sub(meta.acq_time_ns));
        o.shared.record_frame(latency);
        o.shared.maybe_publish();
        Ok(())
    }

    /// [`publish`](Self::publish) with the payload viewed as elements of `T`.
    pub fn publish_typed<T: Element>(
        &self,
        meta: FrameMeta,
        shape: &[u64],
        fill: impl FnOnce(&mut [T]),
    ) -> Result<()> {
        self.check_dtype(T::DTYPE)?;
        self.publish(meta, shape, |buf| fill(bytemuck::cast_slice_mut(buf)))
    }

    /// Publish a copy of `data`.
    pub fn publish_slice<T: Element>(
        &self,
        meta: FrameMeta,
        shape: &[u64],
        data: &[T],
    ) -> Result<()> {
        self.check_dtype(T::DTYPE)?;
        let src: &[u8] = bytemuck::cast_slice(data);
        let expected = check_shape(&self.inner.name, &self.inner.spec, shape)?;
        if src.len() != expected {
            return Err(Error::Port(format!(
                "output {:?}: {} bytes given for shape {shape:?} ({expected} bytes)",
                self.inner.name,
                src.len()
            )));
        }
        self.publish(meta, shape, |buf| buf.copy_from_slice(src))
    }

    /// Send end-of-stream: consumers finish once all their inputs have ended.
    pub fn finish(&self) -> Result<()> {
        let o = &*self.inner;
        if o.finished.replace(true) {
            return Ok(());
        }
        let mut header = TensorHeader::new(o.spec.dtype, &[0]).expect("rank 1");
        header.flags = flags::END_OF_STREAM;
        o.port.deliver_to_all();
        self.send(header, 0, |_| {})?;
        self.wait_for_acks();
        Ok(())
    }

    /// Stay until every graph consumer has acknowledged end-of-stream: iceoryx2 discards
    /// a departed publisher's samples that a subscriber has not connected to yet, so a
    /// producer that exits at once can lose its last frames. Not when stopping: then the
    /// consumers are going away too.
    fn wait_for_acks(&self) {
        let o = &*self.inner;
        let want = o.port.config.consumers;
        let mut seen = vec![false; want];
        let deadline = Instant::now() + EOS_ACK_TIMEOUT;
        while seen.iter().any(|s| !s) && !stop_requested() {
            let _ = o.port.acks.try_wait(|event| {
                if let Some(i) = event.id.as_value().checked_sub(1)
                    && i < want
                {
                    seen[i] = true;
                }
            });
            if Instant::now() > deadline {
                tracing::warn!(
                    "output {:?}: {} of {want} consumers acknowledged end-of-stream within {EOS_ACK_TIMEOUT:?}",
                    o.name,
                    seen.iter().filter(|s| **s).count()
                );
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn check_dtype(&self, d: DType) -> Result<()> {
        if d != self.inner.spec.dtype {
            return Err(Error::Port(format!(
                "output {:?} is declared {} but the node wrote {d}",
                self.inner.name, self.inner.spec.dtype
            )));
        }
        Ok(())
    }

    fn send(
        &self,
        mut header: TensorHeader,
        bytes: usize,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<()> {
        let o = &*self.inner;
        o.port.refresh_subscribers();
        let publisher = &o.port.publisher;
        let sample = publisher.loan_slice_uninit(bytes.max(1)).map_err(|e| {
            Error::transport(format!("output {:?}: cannot loan {bytes} bytes", o.name), e)
        })?;
        // SAFETY: u8 has no invalid bit patterns and the segment is mapped memory; the
        // contract of `fill` is to overwrite the payload before it is sent.
        let mut sample = unsafe { sample.assume_init() };
        fill(&mut sample.payload_mut()[..bytes]);
        {
            let mut seq = o.seq.borrow_mut();
            header.seq = *seq;
            *seq += 1;
        }
        header.epoch = o.epoch;
        header.pub_time_ns = now_ns();
        *sample.user_header_mut() = header;
        sample
            .send()
            .map_err(|e| Error::transport(format!("output {:?}: send failed", o.name), e))?;
        o.port
            .notifier
            .notify()
            .map_err(|e| Error::transport(format!("output {:?}: notify failed", o.name), e))?;
        Ok(())
    }

    /// No edge may lose its first frames to a consumer that is still starting: frames sent
    /// before a consumer connects would be lost without being counted anywhere.
    fn wait_for_consumers(&self) -> Result<()> {
        let o = &*self.inner;
        if *o.connected.borrow() {
            return Ok(());
        }
        let want = o.port.config.consumers;
        let mut seen = vec![false; want];
        let deadline = Instant::now() + CONNECT_TIMEOUT;
        let mut last_hello: Option<Instant> = None;
        while seen.iter().any(|s| !s) {
            if stop_requested() {
                return Err(Error::Port("stopped while waiting for consumers".into()));
            }
            if Instant::now() > deadline {
                tracing::warn!(
                    "output {:?}: {} of {want} consumers connected after {CONNECT_TIMEOUT:?}; sending anyway",
                    o.name,
                    seen.iter().filter(|s| **s).count()
                );
                break;
            }
            if last_hello.is_none_or(|t| t.elapsed() > HELLO_INTERVAL) {
                last_hello = Some(Instant::now());
                o.port
                    .notifier
                    .notify_with_custom_event_id(transport::HELLO_EVENT)
                    .map_err(|e| {
                        Error::transport(format!("output {:?}: notify failed", o.name), e)
                    })?;
            }
            let _ = o.port.acks.try_wait(|event| {
                let first = transport::connected_event(0).as_value();
                if let Some(i) = event.id.as_value().checked_sub(first)
                    && i < want
                {
                    seen[i] = true;
                }
            });
            o.shared.maybe_publish();
            std::thread::sleep(Duration::from_millis(1));
        }
        *o.connected.borrow_mut() = true;
        Ok(())
    }
}

/// Payload bytes of `shape` if it matches the declared output, else an error naming both.
fn check_shape(name: &str, spec: &OutputSpec, shape: &[u64]) -> Result<usize> {
    let fits = shape.len() == spec.shape.len()
        && spec.shape.iter().zip(shape).all(|(d, s)| match d {
            Dim::Fixed(v) => v == s,
            Dim::Symbol(_) => true,
        });
    let bytes = spec.dtype.payload_bytes(shape).ok();
    match (fits, bytes) {
        (true, Some(b)) if spec.max_bytes.is_none_or(|m| b <= m) => Ok(b),
        _ => Err(Error::Port(format!(
            "output {name:?}: shape {shape:?} does not fit the declared {}{} (max_bytes {:?})",
            spec.dtype,
            crate::graph::spec::shape_to_string(&spec.shape),
            spec.max_bytes
        ))),
    }
}

struct InputPort {
    name: String,
    table: InputTable,
    upstream: OutputSpec,
    subscriber: transport::TensorSubscriber,
    /// How this input answers its producer (hello, end-of-stream), and its consumer index.
    ack: Option<(iceoryx2::port::notifier::Notifier<Ipc>, usize)>,
    /// This input's block in the node's counters.
    counter: usize,
    /// (epoch, seq) of the last sample, to count samples lost in the ring.
    last: Option<(u32, u64)>,
    rejected_logged: bool,
}

struct WaitOwner {
    waitset: WaitSet<Ipc>,
    listeners: Vec<Listener<Ipc>>,
}

type Guards<'a> = Vec<WaitSetGuard<'a, 'a, Ipc>>;

self_cell::self_cell!(
    struct Waiter {
        owner: WaitOwner,
        #[not_covariant]
        dependent: Guards,
    }
);

/// What [`Inputs::next_event`] returns.
pub enum InputEvent {
    /// The next aligned input set.
    Set(InputSet),
    /// This input sent end-of-stream, and every frame it sent before has been returned in a
    /// set (or dropped by alignment).
    Ended(String),
}

/// A node's inputs. [`recv`](Inputs::recv) returns the next aligned set.
pub struct Inputs {
    ports: Vec<InputPort>,
    aligner: Aligner<Received>,
    /// Per port: [`InputEvent::Ended`] has been returned for it.
    ended_reported: Vec<bool>,
    waiter: Waiter,
    wake: WakeMode,
    /// Look for data this often instead of being woken by producers ([`Inputs::polled`]).
    poll: Option<Duration>,
    shared: Rc<Shared>,
    sink: bool,
    /// This process is the node's first incarnation (epoch 0).
    first_run: bool,
}

impl Inputs {
    /// Never be woken by a producer: look for new data every `period` instead. For
    /// observers such as bridges and monitors: on a machine with few cores, one more process
    /// waking for every frame delays the graph's own consumers; a polled one does not
    /// compete at frame time, at the price of up to `period` of latency of its own.
    pub fn polled(mut self, period: Duration) -> Inputs {
        self.poll = Some(period);
        self
    }

    /// The next input set, or `None` when every input has ended or the node is stopping.
    pub fn recv(&mut self) -> Result<Option<InputSet>> {
        loop {
            match self.next_event()? {
                Some(InputEvent::Set(set)) => return Ok(Some(set)),
                Some(InputEvent::Ended(_)) => continue,
                None => return Ok(None),
            }
        }
    }

    /// [`recv`](Self::recv), and also each input's end the moment it is reached, for nodes
    /// that pass ends on per input (a bridge: one port's remote consumers finish while the
    /// others run on). `None` when every input has ended or the node is stopping.
    pub fn next_event(&mut self) -> Result<Option<InputEvent>> {
        loop {
            if stop_requested() {
                return Ok(None);
            }
            self.drain()?;
            let set = self.aligner.next(Instant::now());
            self.shared
                .add_drops(&self.aligner.take_drops(), &self.ports);
            if let Some(set) = set {
                return Ok(Some(InputEvent::Set(self.deliver(set))));
            }
            if let Some(i) =
                (0..self.ports.len()).find(|&i| !self.ended_reported[i] && self.aligner.drained(i))
            {
                self.ended_reported[i] = true;
                return Ok(Some(InputEvent::Ended(self.ports[i].name.clone())));
            }
            if self.aligner.finished() {
                return Ok(None);
            }
            self.shared.maybe_publish();
            self.wait()?;
        }
    }

    fn deliver(&mut self, set: Aligned<Received>) -> InputSet {
        let mut meta = FrameMeta {
            frame_id: set.frame_id,
            acq_time_ns: u64::MAX,
            flags: if set.partial {
                flags::PARTIAL_INPUTS
            } else {
                0
            },
        };
        for r in set.items.iter().flatten() {
            let h = r.header();
            meta.acq_time_ns = meta.acq_time_ns.min(h.acq_time_ns);
            meta.flags |= h.flags & !flags::END_OF_STREAM;
        }
        if meta.acq_time_ns == u64::MAX {
            meta.acq_time_ns = 0;
        }
        self.shared.stats.borrow_mut().frames_in += 1;
        for (port, item) in self.ports.iter().zip(&set.items) {
            if item.is_some() {
                self.shared
                    .counters
                    .add_input(port.counter, InputCount::Delivered, 1);
            }
        }
        if self.sink {
            // A sink's latency is acquisition to receipt.
            let latency = (meta.acq_time_ns > 0).then(|| now_ns().saturating_sub(meta.acq_time_ns));
            self.shared.record_frame(latency);
        }
        InputSet {
            names: self.ports.iter().map(|p| p.name.clone()).collect(),
            items: set.items,
            meta,
        }
    }

    /// Move what the subscribers hold into the aligner, checking every header.
    fn drain(&mut self) -> Result<()> {
        let now = Instant::now();
        let now_ns = now_ns();
        for (i, port) in self.ports.iter_mut().enumerate() {
            let lossless = port.table.overflow == Overflow::Block;
            // A lossless input leaves samples in iceoryx2's queue (back-pressure) when full.
            while !lossless || self.aligner.has_room(i) {
                let sample = match port.subscriber.receive() {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(e) => {
                        return Err(Error::transport(
                            format!("input {:?}: receive failed", port.name),
                            e,
                        ));
                    }
                };
                let h = *sample.user_header();
                let lost = match port.last {
                    Some((epoch, seq)) if epoch == h.epoch => h.seq.saturating_sub(seq + 1),
                    // Producers wait for their graph consumers before the first frame, so
                    // when both sides are on their first run, samples before the first one
                    // received were lost in the ring, not sent before we subscribed.
                    None if self.first_run && h.epoch == 0 => h.seq,
                    _ => 0,
                };
                self.shared.stats.borrow_mut().dropped_overflow += lost;
                let counters = &self.shared.counters;
                counters.add_input(port.counter, InputCount::Overflow, lost);
                port.last = Some((h.epoch, h.seq));
                if h.is_end_of_stream() {
                    self.aligner.end(i);
                    if let Some((notifier, index)) = &port.ack
                        && let Err(e) =
                            notifier.notify_with_custom_event_id(transport::ack_event(*index))
                    {
                        tracing::warn!(
                            "input {:?}: cannot acknowledge end-of-stream: {e:?}",
                            port.name
                        );
                    }
                    continue;
                }
                counters.add_input(port.counter, InputCount::Received, 1);
                match validate(&port.upstream, &sample) {
                    Ok(bytes) => {
                        let age = match h.acq_time_ns {
                            0 => Duration::ZERO, // no acquisition time, no age
                            t => Duration::from_nanos(now_ns.saturating_sub(t)),
                        };
                        let item = Received { sample, bytes };
                        self.aligner.push(i, h.frame_id, item, age, now);
                    }
                    Err(why) => {
                        counters.add_input(port.counter, InputCount::Malformed, 1);
                        self.shared.stats.borrow_mut().dropped_malformed += 1;
                        if !port.rejected_logged {
                            port.rejected_logged = true;
                            tracing::error!(
                                "input {:?}: malformed tensor rejected (counted as dropped): {why}",
                                port.name
                            );
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn wait(&mut self) -> Result<()> {
        let timeout = self
            .aligner
            .next_deadline()
            .map(|d| d.saturating_duration_since(Instant::now()))
            .unwrap_or(STATS_INTERVAL)
            .min(STATS_INTERVAL);
        if let Some(period) = self.poll {
            std::thread::sleep(timeout.min(period));
            // Drains the events producers sent meanwhile, and answers their hellos.
            self.answer_hellos();
            return Ok(());
        }
        if self.wake == WakeMode::Spin {
            let until = Instant::now() + timeout;
            let mut last_poll = Instant::now();
            while Instant::now() < until {
                if self
                    .ports
                    .iter()
                    .any(|p| p.subscriber.has_samples().unwrap_or(true))
                {
                    return Ok(());
                }
                // Producers' hellos are events; a spinning node looks at them every millisecond.
                if last_poll.elapsed() > Duration::from_millis(1) {
                    last_poll = Instant::now();
                    self.answer_hellos();
                }
                std::hint::spin_loop();
            }
            return Ok(());
        }
        let result = self.waiter.with_dependent(|owner, _guards| {
            owner
                .waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
        });
        self.answer_hellos();
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => latch_stop(),
            Ok(_) => {}
            Err(e) => return Err(Error::transport("WaitSet wait failed", e)),
        }
        Ok(())
    }

    /// Drain the inputs' events; for a producer's hello, open this side of the connection
    /// to it and answer that we are connected.
    fn answer_hellos(&mut self) {
        let owner = self.waiter.borrow_owner();
        for (port, listener) in self.ports.iter().zip(&owner.listeners) {
            let mut hello = false;
            let _ = listener.try_wait(|e| hello |= e.id == transport::HELLO_EVENT);
            if !hello {
                continue;
            }
            if let Err(e) = port.subscriber.update_connections() {
                tracing::warn!(
                    "input {:?}: cannot connect to the producer: {e:?}",
                    port.name
                );
                continue;
            }
            if let Some((notifier, index)) = &port.ack
                && let Err(e) =
                    notifier.notify_with_custom_event_id(transport::connected_event(*index))
            {
                tracing::warn!("input {:?}: cannot answer the producer: {e:?}", port.name);
            }
        }
    }
}

/// Payload size if the sample's header is well formed and matches the upstream declaration.
fn validate(
    upstream: &OutputSpec,
    sample: &Sample<Ipc, [u8], TensorHeader>,
) -> std::result::Result<usize, String> {
    let h = sample.user_header();
    if h.version != crate::tensor::HEADER_VERSION {
        return Err(format!(
            "header version {} (expected {})",
            h.version,
            crate::tensor::HEADER_VERSION
        ));
    }
    if h.dtype() != Some(upstream.dtype) {
        return Err(format!(
            "dtype code {} (declared {})",
            h.dtype, upstream.dtype
        ));
    }
    check_shape("upstream", upstream, h.shape()).map_err(|e| e.to_string())?;
    let bytes = h.payload_bytes().ok_or("payload size overflows")?;
    if sample.payload().len() < bytes {
        return Err(format!(
            "payload {} bytes, header says {bytes}",
            sample.payload().len()
        ));
    }
    Ok(bytes)
}

/// One received tensor, read in place in shared memory.
pub struct Received {
    sample: Sample<Ipc, [u8], TensorHeader>,
    bytes: usize,
}

impl std::fmt::Debug for Received {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Received")
            .field("header", self.header())
            .finish()
    }
}

impl Received {
    pub fn header(&self) -> &TensorHeader {
        self.sample.user_header()
    }

    pub fn frame_id(&self) -> u64 {
        self.header().frame_id
    }

    pub fn shape(&self) -> &[u64] {
        self.header().shape()
    }

    pub fn dtype(&self) -> DType {
        self.header().dtype().expect("validated on receipt")
    }

    pub fn bytes(&self) -> &[u8] {
        &self.sample.payload()[..self.bytes]
    }

    /// The payload as elements of `T`, without copying.
    pub fn as_slice<T: Element>(&self) -> Result<&[T]> {
        if T::DTYPE != self.dtype() {
            return Err(Error::Port(format!(
                "tensor is {}, not {}",
                self.dtype(),
                T::DTYPE
            )));
        }
        bytemuck::try_cast_slice(self.bytes())
            .map_err(|e| Error::Port(format!("cannot view payload: {e}")))
    }
}

/// Inputs of one frame, aligned by frame id.
pub struct InputSet {
    names: Vec<String>,
    items: Vec<Option<Received>>,
    meta: FrameMeta,
}

impl InputSet {
    /// Frame id, earliest acquisition time and merged flags of the set: pass it to
    /// `publish` so results carry their source frame.
    pub fn meta(&self) -> FrameMeta {
        self.meta
    }

    pub fn frame_id(&self) -> u64 {
        self.meta.frame_id
    }

    pub fn try_get(&self, name: &str) -> Option<&Received> {
        let i = self.names.iter().position(|n| n == name)?;
        self.items[i].as_ref()
    }

    pub fn get(&self, name: &str) -> Result<&Received> {
        self.try_get(name).ok_or_else(|| {
            if self.names.iter().any(|n| n == name) {
                Error::Port(format!(
                    "input {name:?} missing from partial set {}",
                    self.meta.frame_id
                ))
            } else {
                Error::Port(format!(
                    "no input {name:?} (inputs: {})",
                    self.names.join(", ")
                ))
            }
        })
    }

    /// `(name, tensor)` for every input present in the set.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Received)> {
        self.names
            .iter()
            .zip(&self.items)
            .filter_map(|(n, r)| r.as_ref().map(|r| (n.as_str(), r)))
    }
}
