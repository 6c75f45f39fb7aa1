//! [`NodeContext`], what a running node's body is handed, and [`run_node`], which turns a
//! process's arguments into one, runs the body and turns its result into an exit status.

use super::accounting::{Accounting, STATS_INTERVAL};
use super::env;
use super::in_process::InProcess;
use super::inputs::Inputs;
use super::outputs::{Output, OutputInner};
use super::stop::{latch_stop, stop_requested};
use crate::contract::Contract;
use crate::counters::Counters;
use crate::entry::NodeEntry;
use crate::error::{Context, Error, ErrorKind, ExitClass, Result};
use crate::graph::{Graph, NodeSpec, OutputSpec, check, split_port};
use crate::heap::HeapPolicy;
use crate::stats::NodeStats;
use crate::transport::{self, Ipc};
use serde::de::DeserializeOwned;
use std::cell::RefCell;
use std::process::ExitCode;
use std::rc::Rc;
use std::time::{Duration, Instant};

/// How long a node stays after its last statistics record, so the supervisor (polling
/// every 20 ms) has connected to it before the publisher goes away.
const STATS_LINGER: Duration = Duration::from_millis(60);

/// How a node's ports reach its neighbours.
pub(super) enum Transport {
    /// iceoryx2 shared memory, between node processes.
    Shared(iceoryx2::node::Node<Ipc>),
    /// Fed and captured within this process ([`crate::testing`]).
    InProcess(InProcess),
}

/// Everything a running node needs: its graph entry, params, ports and statistics.
pub struct NodeContext {
    pub(super) graph: Graph,
    index: usize,
    pub(super) contract: Contract,
    pub(super) epoch: u32,
    pub(super) frame_limit: Option<u64>,
    /// Wall-clock ns the run's sources count their frame slots from ([`env::CLOCK_ORIGIN`]).
    pub(super) clock_origin_ns: Option<u64>,
    args: Vec<String>,
    pub(super) transport: Transport,
    pub(super) accounting: Rc<Accounting>,
    pub(super) outputs: RefCell<Vec<Rc<OutputInner>>>,
}

/// Run a node: answers `--contract`, parses `--graph/--node`, sets up logging and the heap
/// ([`crate::heap`]), runs `body`, sends end-of-stream on success and maps errors to a
/// non-zero exit code.
pub fn run_node(contract: Contract, body: impl FnOnce(&mut NodeContext) -> Result<()>) -> ExitCode {
    let args = std::env::args().skip(1).collect();
    ExitCode::from(run_node_with_args(contract, args, body))
}

/// [`run_node`] on the node's arguments `args`, returning its exit status: for a host that
/// embeds the SDK, such as the Python package, whose node arguments are not the process's.
pub fn run_node_with_args(
    contract: Contract,
    args: Vec<String>,
    body: impl FnOnce(&mut NodeContext) -> Result<()>,
) -> u8 {
    const SUCCESS: u8 = 0;
    if args.iter().any(|a| a == "--contract") {
        match serde_json::to_string_pretty(&contract) {
            Ok(json) => return answer(&json),
            Err(e) => {
                eprintln!("cannot serialise contract: {e}");
                return ExitClass::FAILURE_CODE;
            }
        }
    }
    if args.iter().any(|a| a == "--help" || a == "-h") {
        return answer(&format!(
            "{} — {}\n\nusage: {} --graph GRAPH.toml --node ID [--host HOST] [node args]\n       {} --contract",
            contract.kind, contract.summary, contract.kind, contract.kind
        ));
    }
    crate::logging::init();
    match HeapPolicy::from_env() {
        Ok(policy) => policy.apply(),
        Err(e) => {
            tracing::error!("{}", e.report());
            return e.exit_class().code();
        }
    }
    let mut ctx = match NodeContext::from_args(contract, args) {
        Ok(ctx) => ctx,
        Err(e) => {
            tracing::error!("{}", e.report());
            return e.exit_class().code();
        }
    };
    match body(&mut ctx) {
        Ok(()) => {
            ctx.finish();
            SUCCESS
        }
        Err(e) => {
            tracing::error!("{}", e.report());
            ctx.accounting.publish();
            std::thread::sleep(STATS_LINGER);
            e.exit_class().code()
        }
    }
}

/// Print an answer to a query flag on stdout; true once it is written. A reader that
/// stops early (`--contract | head`) is not an error of the node, unlike `println!`, which
/// panics on the broken pipe.
pub(crate) fn print_answer(text: &str) -> bool {
    use std::io::Write;
    match writeln!(std::io::stdout().lock(), "{text}") {
        Ok(()) => true,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => true,
        Err(e) => {
            eprintln!("cannot write to stdout: {e}");
            false
        }
    }
}

/// The exit status of answering a query flag with `text`.
fn answer(text: &str) -> u8 {
    if print_answer(text) {
        0
    } else {
        ExitClass::FAILURE_CODE
    }
}

fn parse_env<T: std::str::FromStr>(name: &str) -> Result<Option<T>> {
    match std::env::var(name) {
        Ok(v) => v
            .parse()
            .map(Some)
            .map_err(|_| Error::configuration(format!("{name}={v:?} is not a valid number"))),
        Err(_) => Ok(None),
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
            Error::configuration(format!(
                "no graph file: pass --graph FILE or set {}",
                env::GRAPH
            ))
        })?;
        let node_id = node_id.ok_or_else(|| {
            Error::configuration(format!("no node id: pass --node ID or set {}", env::NODE))
        })?;
        let epoch = parse_env(env::EPOCH)?.unwrap_or(0);
        let frame_limit = parse_env(env::MAX_FRAMES)?;
        let mut graph = Graph::load(graph_path)?;
        if let Ok(profile) = std::env::var(env::PROFILE) {
            graph = graph.with_profile(&profile).map_err(Error::configuration)?;
        }
        let graph = graph
            .view_for(host.as_deref())
            .map_err(Error::configuration)?;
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
        let index = checked_entry(&graph, node_id, &contract)?;
        stop_requested(); // installs iceoryx2's signal handler before any work starts
        transport::quiet_iceoryx2();
        let namespace = graph.shm_namespace();
        let iox = transport::create_iox_node(&transport::iox_node_name(&namespace, node_id))?;
        let stats_pub = transport::open_stats_service(&iox, &namespace, node_id)?
            .publisher_builder()
            .create()
            .context(ErrorKind::Transport, "cannot create stats publisher")?;
        let spec = graph.nodes().nth(index).expect("index found");
        let (inputs, outputs) = (spec.inputs.len(), spec.outputs.len());
        let counters = match std::env::var_os(env::COUNTERS) {
            Some(path) => Counters::open(std::path::Path::new(&path), inputs, outputs)?,
            None => Counters::in_memory(inputs, outputs),
        };
        let accounting = Accounting::new(stats(epoch), Some(stats_pub), counters);
        accounting.publish();
        Ok(NodeContext {
            graph,
            index,
            contract,
            epoch,
            frame_limit,
            clock_origin_ns: parse_env(env::CLOCK_ORIGIN)?,
            args,
            transport: Transport::Shared(iox),
            accounting: Rc::new(accounting),
            outputs: RefCell::new(vec![]),
        })
    }

    /// A node of `graph` whose inputs are `transport`'s fed frames and whose outputs it
    /// captures: the same entry check as [`new`](Self::new), without shared memory.
    pub(crate) fn in_process(
        graph: Graph,
        node_id: &str,
        contract: Contract,
        frame_limit: Option<u64>,
        args: Vec<String>,
        transport: InProcess,
    ) -> Result<NodeContext> {
        let index = checked_entry(&graph, node_id, &contract)?;
        let spec = graph.nodes().nth(index).expect("index found");
        let counters = Counters::in_memory(spec.inputs.len(), spec.outputs.len());
        Ok(NodeContext {
            accounting: Rc::new(Accounting::new(stats(0), None, counters)),
            graph,
            index,
            contract,
            epoch: 0,
            frame_limit,
            clock_origin_ns: None,
            args,
            transport: Transport::InProcess(transport),
            outputs: RefCell::new(vec![]),
        })
    }

    /// The node's id in the graph.
    pub fn id(&self) -> &str {
        &self.spec().id
    }

    /// The graph this node runs in (this host's view of it).
    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    /// The contract the node runs under.
    pub fn contract(&self) -> &Contract {
        &self.contract
    }

    /// This node's entry in the graph.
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
        self.accounting.maybe_publish();
        !stop_requested()
    }

    /// Sleep, waking early on a stop request; returns whether the node should keep going.
    pub fn sleep(&self, d: Duration) -> bool {
        let until = Instant::now() + d;
        loop {
            self.accounting.maybe_publish();
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return !stop_requested();
            }
            let step = left.min(STATS_INTERVAL);
            match &self.transport {
                Transport::Shared(iox) => {
                    if iox.wait(step).is_err() {
                        latch_stop();
                        return false;
                    }
                }
                Transport::InProcess(_) => std::thread::sleep(step),
            }
        }
    }

    /// Output `name` of this node, as the graph declares it; opened once, later calls
    /// share it.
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
            .clone()
            .into_inner();
        Output::open(self, self.id().to_string(), name, spec)
    }

    /// Output `name` where the graph declares it (a contract's optional output), `None` where
    /// it does not.
    pub fn optional_output(&self, name: &str) -> Result<Option<Output>> {
        if self.spec().outputs.contains_key(name) {
            self.output(name).map(Some)
        } else {
            Ok(None)
        }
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
            .clone()
            .into_inner();
        Output::open(self, node.to_string(), name, spec)
    }

    /// Count frames this node lost without an iceoryx2 queue noticing: `remote` for frames
    /// lost between hosts, `malformed` for messages rejected on arrival.
    pub fn count_dropped(&self, remote: u64, malformed: u64) {
        let mut s = self.accounting.stats.borrow_mut();
        s.dropped_remote += remote;
        s.dropped_malformed += malformed;
    }

    /// The node's connected inputs, aligned by frame id when there are several.
    pub fn inputs(&self) -> Result<Inputs> {
        Inputs::open(self, false)
    }

    /// The node's connected inputs, not aligned: every frame of every input arrives alone
    /// (an [`InputSet`](super::InputSet) holding that one input), in arrival order. For
    /// nodes that must see every frame whether or not its partners exist, such as
    /// recorders and viewers.
    pub fn inputs_unaligned(&self) -> Result<Inputs> {
        Inputs::open(self, true)
    }

    /// End-of-stream on every output and a last statistics record.
    pub(crate) fn finish(&self) {
        Output::finish_all(self);
        self.accounting.stats.borrow_mut().finished = 1;
        self.accounting.publish();
        if let Transport::Shared(_) = self.transport {
            std::thread::sleep(STATS_LINGER);
        }
    }

    /// The node's statistics record as of now.
    pub(crate) fn stats(&self) -> NodeStats {
        self.accounting.snapshot()
    }

    /// What the in-process transport captured, for [`crate::testing`].
    pub(crate) fn in_process_transport(&self) -> Option<&InProcess> {
        match &self.transport {
            Transport::InProcess(p) => Some(p),
            Transport::Shared(_) => None,
        }
    }
}

/// Where `node_id` is in `graph`, once its entry is known to honour `contract`: the node
/// refuses a graph entry that does not.
fn checked_entry(graph: &Graph, node_id: &str, contract: &Contract) -> Result<usize> {
    let index = graph
        .nodes()
        .position(|n| n.id.as_str() == node_id)
        .ok_or_else(|| {
            Error::configuration(format!("graph {:?} has no node {node_id:?}", graph.name()))
        })?;
    let mut rep = graph.reporter();
    check::check_contract(
        graph,
        graph.nodes().nth(index).expect("index found"),
        contract,
        &mut rep,
    );
    if rep.out.has_errors() {
        return Err(Error::Contract(rep.out.to_string()));
    }
    Ok(index)
}

/// A node's first statistics record.
fn stats(epoch: u32) -> NodeStats {
    NodeStats {
        pid: std::process::id(),
        epoch,
        ..NodeStats::default()
    }
}
