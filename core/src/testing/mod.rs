//! Run a node's body inside a test process: fed input tensors, captured outputs, no
//! iceoryx2 and no processes (like dora's `DoraNode::init_testing`).
//!
//! The body is the very closure [`run_node`](crate::node::run_node) takes. [`NodeTest`]
//! builds the node's graph entry from its [`Contract`], the params a test sets and the
//! ports it declares, and the node checks it exactly as at a real start: unknown params,
//! kinds, ranges, required inputs and port types are refused with the same messages, and
//! params the test leaves out take the contract's defaults. Frames then go through the
//! same checks, counters and [`align`](crate::align) policy as frames from shared memory.
//!
//! # The pattern for a node crate
//!
//! Keep the node's body and contract in its library, and `main` a one-liner:
//!
//! ```ignore
//! // src/lib.rs
//! pub fn contract() -> Contract { Contract::new("gradeflow-scale", "…") /* … */ }
//! pub fn run(ctx: &mut NodeContext) -> Result<()> { /* ctx.param, ctx.inputs, … */ }
//!
//! // src/main.rs
//! fn main() -> std::process::ExitCode {
//!     gradeflow_core::node::run_node(gradeflow_scale::contract(), gradeflow_scale::run)
//! }
//! ```
//!
//! and test the library in process (`tests/in_process.rs`, or a `#[cfg(test)]` module):
//!
//! ```
//! use gradeflow_core::prelude::*;
//! use gradeflow_core::testing::{NodeTest, fixed};
//!
//! fn contract() -> Contract {
//!     Contract::new("scale", "multiplies an f32 tensor")
//!         .param(ParamContract::float("factor").default(2.0))
//!         .input(PortContract::new("in").dtype(DType::F32))
//!         .output(PortContract::new("out").same_as("in"))
//! }
//!
//! fn run(ctx: &mut NodeContext) -> Result<()> {
//!     let factor: f32 = ctx.param("factor")?;
//!     let out = ctx.output("out")?;
//!     let mut inputs = ctx.inputs()?;
//!     while let Some(set) = inputs.recv()? {
//!         let x = set.get("in")?;
//!         let src = x.as_slice::<f32>()?;
//!         out.publish_typed::<f32>(set.meta(), x.shape(), |dst| {
//!             for (d, s) in dst.iter_mut().zip(src) { *d = s * factor; }
//!         })?;
//!     }
//!     Ok(())
//! }
//!
//! # fn main() -> Result<()> {
//! let meta = FrameMeta { frame_id: 7, acq_time_ns: 0, flags: 0 };
//! let run = NodeTest::new(contract())
//!     .param("factor", 3.0)
//!     // The contract leaves the shape open, so the test declares what its producer sends;
//!     // the output (`same_as = "in"`) follows.
//!     .input("in", DType::F32, fixed(&[2]))
//!     .feed_slice("in", meta, &[2], &[1.0f32, 2.0])
//!     .end("in")
//!     .run(run)?;
//! let out = run.frames("out")?;
//! assert_eq!(out[0].as_slice::<f32>()?, [3.0, 6.0]);
//! assert_eq!(out[0].meta(), meta);
//! assert!(run.ended("out")?);
//! # Ok(())
//! # }
//! ```
//!
//! Every fed frame is there when the node starts, as if its producers had sent them all
//! at once: a lossless input takes them in order; a latest-only one keeps the newest and
//! counts the rest as dropped (by alignment, where iceoryx2's ring would have overwritten
//! them). A fed input with no end-of-stream makes the node's `recv` fail with a message
//! saying so, instead of waiting forever as a real node would.

#![warn(missing_docs)]

use crate::contract::{Contract, Refusal};
use crate::entry::NodeEntry;
use crate::error::{Error, ExitClass, Result};
use crate::graph::spec::DTypeSet;
use crate::graph::{AlignPolicy, Dim, Graph, OutputSpec, Overflow};
use crate::node::{AlignedBytes, FedFrame, FrameMeta, NodeContext};
use crate::tensor::{DType, Element, TensorHeader, flags, now_ns};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::PathBuf;
use toml::{Table, Value};

mod run;
use run::Published;
pub use run::{Frame, Run};

/// The message of a node's refusal to start (from [`NodeTest::run`] or
/// [`NodeTest::run_validated`]), which must be a configuration error, never restarted into.
/// Panics when the node ran, or failed otherwise.
pub fn refusal(ran: Result<Run>) -> String {
    match ran {
        Ok(_) => panic!("the node started"),
        Err(e) => {
            assert_eq!(e.exit_class(), ExitClass::Configuration, "{e}");
            e.to_string()
        }
    }
}

/// A concrete shape as a port declaration's dims.
pub fn fixed(dims: &[u64]) -> Vec<Dim> {
    dims.iter().copied().map(Dim::Fixed).collect()
}

/// How an input is delivered: the graph's input keys, with the graph's defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delivery {
    /// `queue`: how many frames the input holds.
    pub queue: usize,
    /// `overflow`: lossless (`Block`) or latest-only.
    pub overflow: Overflow,
    /// `max_age_ms`: older frames are dropped as expired.
    pub max_age_ms: Option<u64>,
}

impl Default for Delivery {
    fn default() -> Self {
        Delivery {
            queue: crate::graph::spec::default_queue(),
            overflow: Overflow::Block,
            max_age_ms: None,
        }
    }
}

/// One message fed to an input, turned into a tensor message once the ports are known.
enum Fed {
    Frame {
        meta: FrameMeta,
        shape: Vec<u64>,
        /// The element type of a typed feed; a byte feed takes the input's.
        dtype: Option<DType>,
        payload: AlignedBytes,
    },
    End,
}

/// A node under test: its contract, graph entry and fed frames (see the module docs).
pub struct NodeTest {
    contract: Contract,
    id: String,
    params: Table,
    inputs: BTreeMap<String, (OutputSpec, Delivery)>,
    outputs: BTreeMap<String, OutputSpec>,
    /// Outputs of nodes of another host (`node/output`), as a host's view declares them.
    remote: BTreeMap<String, OutputSpec>,
    omitted: BTreeSet<String>,
    feed: BTreeMap<String, Vec<Fed>>,
    align: Option<(u64, AlignPolicy)>,
    frame_limit: Option<u64>,
    args: Vec<String>,
    dir: PathBuf,
}

impl NodeTest {
    /// A node of `contract`, with id `node`, relative paths resolved against the current
    /// directory (a crate's own directory under `cargo test`).
    pub fn new(contract: Contract) -> NodeTest {
        NodeTest {
            contract,
            id: "node".into(),
            params: Table::new(),
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            remote: BTreeMap::new(),
            omitted: BTreeSet::new(),
            feed: BTreeMap::new(),
            align: None,
            frame_limit: None,
            args: vec![],
            dir: PathBuf::from("."),
        }
    }

    /// The node's id in its graph.
    pub fn id(mut self, id: &str) -> Self {
        self.id = id.into();
        self
    }

    /// Set a param as the graph file would (`delay_ms = 5.0`).
    pub fn param(mut self, name: &str, value: impl Into<Value>) -> Self {
        self.params.insert(name.into(), value.into());
        self
    }

    /// The directory path params are relative to, as a graph file's directory is.
    pub fn graph_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.dir = dir.into();
        self
    }

    /// Connect input `name` to a producer that declares `dtype` and `shape`. Needed where
    /// the contract leaves either open; otherwise a fed input takes the contract's.
    pub fn input(self, name: &str, dtype: DType, shape: Vec<Dim>) -> Self {
        let spec = OutputSpec {
            dtype,
            shape,
            max_bytes: None,
        };
        self.input_with(name, spec, Delivery::default())
    }

    /// [`input`](Self::input) with the producer's whole declaration and the input's
    /// delivery keys.
    pub fn input_with(mut self, name: &str, producer: OutputSpec, delivery: Delivery) -> Self {
        self.inputs.insert(name.into(), (producer, delivery));
        self
    }

    /// Declare output `name` in the graph. Needed where the contract leaves its dtype or
    /// shape open (and it is not `same_as` an input).
    pub fn output(self, name: &str, dtype: DType, shape: Vec<Dim>) -> Self {
        self.output_with(
            name,
            OutputSpec {
                dtype,
                shape,
                max_bytes: None,
            },
        )
    }

    /// [`output`](Self::output) with the whole declaration (`max_bytes`).
    pub fn output_with(mut self, name: &str, spec: OutputSpec) -> Self {
        self.outputs.insert(name.into(), spec);
        self
    }

    /// Declare `port` (`node/output`) an output of a node of another host, as a host's view
    /// of a multi-host graph keeps its remote producers: the output that a link's receiving
    /// end publishes on behalf of its producer
    /// ([`NodeContext::remote_output`](crate::node::NodeContext::remote_output)). What the
    /// node publishes there is read back with [`Run::frames`]`(port)`.
    pub fn remote_output(mut self, port: &str, dtype: DType, shape: Vec<Dim>) -> Self {
        let spec = OutputSpec {
            dtype,
            shape,
            max_bytes: None,
        };
        self.remote.insert(port.into(), spec);
        self
    }

    /// Leave output `name` out of the node's graph entry, as a graph that does not declare
    /// one of the contract's optional outputs; otherwise every output whose dtype and shape
    /// the contract fixes (or takes from an input) is declared.
    pub fn without_output(mut self, name: &str) -> Self {
        self.outputs.remove(name);
        self.omitted.insert(name.into());
        self
    }

    /// The node's `[align]` keys.
    pub fn align(mut self, timeout_ms: u64, policy: AlignPolicy) -> Self {
        self.align = Some((timeout_ms, policy));
        self
    }

    /// The supervisor's `--frames N` for a source.
    pub fn frame_limit(mut self, n: u64) -> Self {
        self.frame_limit = Some(n);
        self
    }

    /// The node's `args`.
    pub fn args(mut self, args: &[&str]) -> Self {
        self.args = args.iter().map(|a| a.to_string()).collect();
        self
    }

    /// Feed input `name` a tensor of `shape` whose payload is `bytes`, of the dtype the
    /// input's producer declares.
    pub fn feed(mut self, name: &str, meta: FrameMeta, shape: &[u64], bytes: &[u8]) -> Self {
        self.feed.entry(name.into()).or_default().push(Fed::Frame {
            meta,
            shape: shape.to_vec(),
            dtype: None,
            payload: AlignedBytes::from_slice(bytes),
        });
        self
    }

    /// Feed input `name` a tensor of `shape` holding `data`.
    pub fn feed_slice<T: Element>(
        mut self,
        name: &str,
        meta: FrameMeta,
        shape: &[u64],
        data: &[T],
    ) -> Self {
        self.feed.entry(name.into()).or_default().push(Fed::Frame {
            meta,
            shape: shape.to_vec(),
            dtype: Some(T::DTYPE),
            payload: AlignedBytes::from_slice(bytemuck::cast_slice(data)),
        });
        self
    }

    /// Feed input `name` its end-of-stream. As a real producer cannot publish after its
    /// end, a frame fed after it makes [`run`](Self::run) fail.
    pub fn end(mut self, name: &str) -> Self {
        self.feed.entry(name.into()).or_default().push(Fed::End);
        self
    }

    /// Start a validated node in this process as
    /// [`run_node_validated`](crate::entry::run_node_validated) starts it: `validate` on its
    /// entry and the upstream packing check, then `body` with what `validate` returned.
    pub fn run_validated<V>(
        self,
        validate: impl Fn(&NodeEntry) -> std::result::Result<V, Refusal>,
        body: impl FnOnce(&mut NodeContext, V) -> Result<()>,
    ) -> Result<Run> {
        self.run(|ctx| {
            let value = crate::entry::validated(ctx, validate)?;
            body(ctx, value)
        })
    }

    /// Start the node in this process and run `body` to its end; then, as
    /// [`run_node`](crate::node::run_node) does, send end-of-stream on every output.
    pub fn run(self, body: impl FnOnce(&mut NodeContext) -> Result<()>) -> Result<Run> {
        let inputs = self.connected_inputs()?;
        let outputs = self.declared_outputs(&inputs)?;
        let remote = self.remote_nodes(&outputs)?;
        let graph = self.graph(&inputs, &outputs, &remote)?;
        let mut feed = BTreeMap::new();
        for (name, messages) in self.feed {
            let (producer, _) = &inputs[&name];
            feed.insert(name.clone(), frames(&name, producer, messages)?);
        }
        let transport = crate::node::InProcess {
            feed: feed.into(),
            captures: Default::default(),
        };
        let mut ctx = NodeContext::in_process(
            graph,
            &self.id,
            self.contract,
            self.frame_limit,
            self.args,
            transport,
        )?;
        body(&mut ctx)?;
        ctx.finish();
        let captures = ctx
            .in_process_transport()
            .map(|p| p.captures.take())
            .unwrap_or_default();
        // A republished remote output is captured under its output's name, which
        // `remote_nodes` checked is no other output's.
        let remote_ports = remote.iter().flat_map(|(node, ports)| {
            ports
                .keys()
                .map(move |o| (format!("{node}/{o}"), o.clone()))
        });
        let published = outputs
            .keys()
            .map(|name| (name.clone(), name.clone()))
            .chain(remote_ports)
            .map(|(port, name)| {
                let capture = captures.get(&name).map(|c| &**c);
                (port, Published::from(capture))
            })
            .collect();
        Ok(Run {
            outputs: published,
            stats: ctx.stats(),
        })
    }

    /// The inputs the node's graph entry connects: those declared, and those fed whose
    /// producer the contract fixes.
    fn connected_inputs(&self) -> Result<BTreeMap<String, (OutputSpec, Delivery)>> {
        let mut inputs = self.inputs.clone();
        for name in self.feed.keys() {
            if inputs.contains_key(name) {
                continue;
            }
            let port = self.contract.inputs.iter().find(|p| &p.name == name);
            let Some(port) = port else {
                return Err(misuse(format!(
                    "frames fed to input {name:?}, which the contract of {:?} does not have \
                     (declare it with NodeTest::input if the node takes any inputs)",
                    self.contract.kind
                )));
            };
            let spec = fixed_spec(port.dtype.as_ref(), port.shape.as_deref()).ok_or_else(|| {
                misuse(format!(
                    "input {name:?}: the contract leaves its dtype or shape open; declare \
                     what its producer sends with NodeTest::input"
                ))
            })?;
            inputs.insert(name.clone(), (spec, Delivery::default()));
        }
        Ok(inputs)
    }

    /// The outputs the node's graph entry declares: those the test declares, and those
    /// whose dtype and shape the contract fixes or takes from a connected input.
    fn declared_outputs(
        &self,
        inputs: &BTreeMap<String, (OutputSpec, Delivery)>,
    ) -> Result<BTreeMap<String, OutputSpec>> {
        let mut outputs = self.outputs.clone();
        for port in &self.contract.outputs {
            if outputs.contains_key(&port.name) || self.omitted.contains(&port.name) {
                continue;
            }
            let same = port.same_as.as_ref().and_then(|i| inputs.get(i));
            let spec = match same {
                Some((producer, _)) => Some(producer.clone()),
                None => fixed_spec(port.dtype.as_ref(), port.shape.as_deref()),
            };
            if let Some(spec) = spec {
                outputs.insert(port.name.clone(), spec);
            }
        }
        Ok(outputs)
    }

    /// The remote outputs by node, once each output's name is known to be its own: a
    /// republished output is captured under its name alone.
    fn remote_nodes(
        &self,
        outputs: &BTreeMap<String, OutputSpec>,
    ) -> Result<BTreeMap<String, BTreeMap<String, OutputSpec>>> {
        let mut nodes: BTreeMap<String, BTreeMap<String, OutputSpec>> = BTreeMap::new();
        for (port, spec) in &self.remote {
            let Some((node, name)) = crate::graph::split_port(port) else {
                return Err(misuse(format!("remote output {port:?} is not node/output")));
            };
            let taken =
                outputs.contains_key(name) || nodes.values().any(|ports| ports.contains_key(name));
            if taken || node == self.id {
                return Err(misuse(format!(
                    "remote output {port:?}: another output of the test is named {name:?}, \
                     or the node under test is {node:?}"
                )));
            }
            let ports = nodes.entry(node.into()).or_default();
            ports.insert(name.into(), spec.clone());
        }
        Ok(nodes)
    }

    /// The graph file of the node, one producer for its inputs and the nodes of other
    /// hosts, parsed as any other.
    fn graph(
        &self,
        inputs: &BTreeMap<String, (OutputSpec, Delivery)>,
        outputs: &BTreeMap<String, OutputSpec>,
        remote: &BTreeMap<String, BTreeMap<String, OutputSpec>>,
    ) -> Result<Graph> {
        let producer = format!("{}_producer", self.id);
        let mut feeder = Table::new();
        feeder.insert("id".into(), producer.clone().into());
        feeder.insert("exec".into(), "in-process-feed".into());
        feeder.insert("contract".into(), false.into());
        let produced = inputs
            .iter()
            .map(|(n, (spec, _))| (n.clone(), spec.clone()));
        feeder.insert("outputs".into(), ports_table(produced)?.into());

        let mut node = Table::new();
        node.insert("id".into(), self.id.clone().into());
        node.insert("exec".into(), self.contract.kind.clone().into());
        node.insert("params".into(), self.params.clone().into());
        let mut connected = Table::new();
        for (name, (_, d)) in inputs {
            let mut input = Table::new();
            input.insert("from".into(), format!("{producer}/{name}").into());
            input.insert("queue".into(), to_value(d.queue)?);
            input.insert("overflow".into(), to_value(d.overflow)?);
            if let Some(age) = d.max_age_ms {
                input.insert("max_age_ms".into(), to_value(age)?);
            }
            connected.insert(name.clone(), input.into());
        }
        node.insert("inputs".into(), connected.into());
        let declared = outputs.iter().map(|(n, s)| (n.clone(), s.clone()));
        node.insert("outputs".into(), ports_table(declared)?.into());
        if let Some((timeout_ms, policy)) = self.align {
            let mut align = Table::new();
            align.insert("timeout_ms".into(), to_value(timeout_ms)?);
            align.insert("policy".into(), to_value(policy)?);
            node.insert("align".into(), align.into());
        }

        let mut nodes = vec![feeder.into(), node.into()];
        for (id, ports) in remote {
            let mut other = Table::new();
            other.insert("id".into(), id.clone().into());
            other.insert("exec".into(), "in-process-remote".into());
            other.insert("contract".into(), false.into());
            let declared = ports.iter().map(|(n, s)| (n.clone(), s.clone()));
            other.insert("outputs".into(), ports_table(declared)?.into());
            nodes.push(other.into());
        }

        let mut file = Table::new();
        let mut meta = Table::new();
        meta.insert("name".into(), "in-process".into());
        file.insert("graph".into(), meta.into());
        file.insert("node".into(), Value::Array(nodes));
        let source = toml::to_string(&file)
            .map_err(|e| misuse(format!("cannot write the test's graph: {e}")))?;
        let path = self.dir.join(format!("{}.in-process.toml", self.id));
        let mut graph = Graph::parse(path, source)
            .map_err(|d| Error::Graph(crate::graph::GraphError::Invalid(d)))?;
        // What a host's view makes of another host's nodes (`Graph::view_for`).
        for id in remote.keys() {
            let node = graph
                .node_mut(id)
                .map_err(|e| misuse(format!("remote node {id:?}: {e}")))?;
            node.remote = true;
        }
        Ok(graph)
    }
}

/// A port declaration from a contract that fixes one dtype and a shape.
fn fixed_spec(dtype: Option<&DTypeSet>, shape: Option<&[Dim]>) -> Option<OutputSpec> {
    match (dtype?, shape?) {
        (DTypeSet::One(d), shape) => Some(OutputSpec {
            dtype: *d,
            shape: shape.to_vec(),
            max_bytes: None,
        }),
        _ => None,
    }
}

/// `[outputs]` of a graph node.
fn ports_table(ports: impl Iterator<Item = (String, OutputSpec)>) -> Result<Table> {
    let mut table = Table::new();
    for (name, spec) in ports {
        let mut port = Table::new();
        port.insert("dtype".into(), to_value(spec.dtype)?);
        port.insert("shape".into(), to_value(&spec.shape)?);
        if let Some(m) = spec.max_bytes {
            port.insert("max_bytes".into(), to_value(m)?);
        }
        table.insert(name, port.into());
    }
    Ok(table)
}

fn to_value(v: impl serde::Serialize) -> Result<Value> {
    Value::try_from(v).map_err(|e| misuse(format!("cannot write the test's graph: {e}")))
}

/// The tensor messages fed to input `name`, numbered as its producer would number them.
fn frames(name: &str, producer: &OutputSpec, fed: Vec<Fed>) -> Result<VecDeque<FedFrame>> {
    let mut out = VecDeque::with_capacity(fed.len());
    for (seq, message) in (0u64..).zip(fed) {
        if out
            .back()
            .is_some_and(|f: &FedFrame| f.header.is_end_of_stream())
        {
            return Err(misuse(format!(
                "input {name:?}: a frame fed after its end-of-stream, which no producer can send"
            )));
        }
        let (mut header, payload) = match message {
            Fed::Frame {
                meta,
                shape,
                dtype,
                payload,
            } => {
                let dtype = dtype.unwrap_or(producer.dtype);
                let mut header = TensorHeader::new(dtype, &shape).ok_or_else(|| {
                    misuse(format!("input {name:?}: shape {shape:?} has too many dims"))
                })?;
                header.frame_id = meta.frame_id;
                header.acq_time_ns = meta.acq_time_ns;
                header.flags = meta.flags;
                (header, payload)
            }
            Fed::End => {
                let mut header = TensorHeader::new(producer.dtype, &[0]).expect("rank 1");
                header.flags = flags::END_OF_STREAM;
                (header, AlignedBytes::from_slice(&[]))
            }
        };
        header.seq = seq;
        header.pub_time_ns = now_ns();
        out.push_back(FedFrame { header, payload });
    }
    Ok(out)
}

fn misuse(message: String) -> Error {
    Error::configuration(format!("testing: {message}"))
}

#[cfg(test)]
mod tests;
