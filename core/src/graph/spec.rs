//! The graph file (`graph.toml`) as data. Fields that a diagnostic may point at keep their
//! source span ([`Located`]), so every error can name its file, line and key.

pub use super::located::Located;
use crate::tensor::{DType, PayloadSizeError};
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// The whole graph file: `[graph]`, `[hosts]`, `[[node]]` and `[profile.NAME]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    /// `[graph]`: the graph's name and defaults (required).
    pub graph: Located<GraphMeta>,
    /// `[hosts.NAME]`: machines of a graph split across hosts (default none: everything runs
    /// on this one).
    #[serde(default)]
    pub hosts: BTreeMap<String, Located<HostSpec>>,
    /// `[[node]]`: every node, in file order (default none).
    #[serde(default)]
    pub node: Vec<Located<NodeSpec>>,
    /// `[profile.NAME]`: named delivery profiles (`gradeflow run --profile NAME`), like ROS 2's
    /// QoS presets (default none).
    #[serde(default)]
    pub profile: BTreeMap<String, Located<ProfileSpec>>,
}

/// How the graph's inputs deliver under a profile: each key given here replaces that key of
/// every input, and `[profile.NAME.node.ID]` replaces keys again for one node's inputs. A
/// graph stays lossless for evaluation and gets, for example, a `live` profile for
/// deployment whose inputs drop what is too old to be worth computing.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileSpec {
    /// `description`: free text for the reader (default empty); nothing interprets it.
    #[serde(default)]
    pub description: String,
    /// `queue`: replaces every input's `queue`, in frames (default unset: each keeps its own).
    #[serde(default)]
    pub queue: Option<usize>,
    /// `overflow`: replaces every input's `overflow` (default unset).
    #[serde(default)]
    pub overflow: Option<Overflow>,
    /// `max_age_ms`: replaces every input's age bound, ms (default unset).
    #[serde(default)]
    pub max_age_ms: Option<u64>,
    /// `[profile.NAME.node.ID]`: per node id, keys that replace the profile's own for that
    /// node's inputs (default none).
    #[serde(default)]
    pub node: BTreeMap<String, Located<InputOverrides>>,
}

/// Input keys a profile replaces.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InputOverrides {
    /// `queue`: replaces the input's `queue`, in frames (default unset: kept).
    #[serde(default)]
    pub queue: Option<usize>,
    /// `overflow`: replaces the input's `overflow` (default unset: kept).
    #[serde(default)]
    pub overflow: Option<Overflow>,
    /// `max_age_ms`: replaces the input's age bound, ms (default unset: kept).
    #[serde(default)]
    pub max_age_ms: Option<u64>,
}

impl InputOverrides {
    /// These keys, then `over`'s where it sets them.
    pub fn then(self, over: InputOverrides) -> InputOverrides {
        InputOverrides {
            queue: over.queue.or(self.queue),
            overflow: over.overflow.or(self.overflow),
            max_age_ms: over.max_age_ms.or(self.max_age_ms),
        }
    }

    /// Set these keys on `table`, keeping its own where they are unset.
    pub fn apply(&self, table: &mut InputTable) {
        table.queue = self.queue.unwrap_or(table.queue);
        table.overflow = self.overflow.unwrap_or(table.overflow);
        table.max_age_ms = self.max_age_ms.or(table.max_age_ms);
    }
}

impl ProfileSpec {
    /// What the profile sets on the inputs of node `id`.
    pub fn for_node(&self, id: &str) -> InputOverrides {
        let all = InputOverrides {
            queue: self.queue,
            overflow: self.overflow,
            max_age_ms: self.max_age_ms,
        };
        match self.node.get(id) {
            Some(n) => all.then(**n),
            None => all,
        }
    }
}

/// One machine of a multi-host graph. Edges between hosts travel over Zenoh; edges within
/// a host stay on iceoryx2.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HostSpec {
    /// The Zenoh endpoint this host's outputs are served on, which other hosts connect to
    /// (`tcp/10.0.0.5:7447`, `tls/gpu.local:7447`). Needed when another host consumes them.
    #[serde(default)]
    pub endpoint: Option<Located<String>>,
    /// A Zenoh config file (json5, relative to the graph file) for this host's links: TLS,
    /// user/password authentication, access control. See `zenoh/` for templates.
    #[serde(default)]
    pub zenoh_config: Option<Located<String>>,
}

/// The `[graph]` table.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GraphMeta {
    /// `name`: namespaces the graph's shared-memory services, `gradeflow/<name>/...`
    /// (required).
    pub name: Located<String>,
    /// `description`: free text for the reader (default empty); nothing interprets it.
    #[serde(default)]
    pub description: String,
    /// `default_host`: the host of nodes without `host` in a multi-host graph (default none:
    /// every node must name its host).
    #[serde(default)]
    pub default_host: Option<Located<String>>,
}

/// One `[[node]]` entry: a process, its ports and params, and how it is run.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// `id`: unique in the graph, 1–64 characters from `[A-Za-z0-9_-]` (required); names the
    /// node's services, log lines and summary entry.
    pub id: Located<String>,
    /// `exec`: a workspace binary name, or a path (containing `/`) relative to the graph file,
    /// or a Python script (`*.py`, relative to the graph file) run by `python` (required).
    pub exec: Located<String>,
    /// `python`: the interpreter of a Python `exec`, a path (containing `/`) relative to the
    /// graph file or a program on `PATH` (default: `$GRADEFLOW_PYTHON`, else
    /// `$VIRTUAL_ENV/bin/python`, else `python3`).
    #[serde(default)]
    pub python: Option<Located<String>>,
    /// `args`: extra command-line arguments for the process (default none).
    #[serde(default)]
    pub args: Vec<String>,
    /// `env`: environment variables for the process (default none); names starting with
    /// `GRADEFLOW_` are the supervisor's and refused.
    #[serde(default)]
    pub env: BTreeMap<String, Located<String>>,
    /// `params`: the node's params by name, checked against its contract (default none: every
    /// param at its contract's default).
    #[serde(default)]
    pub params: BTreeMap<String, Located<toml::Value>>,
    /// `[node.inputs]`: input name → the output it reads, `"node/output"` or a table
    /// (default none).
    #[serde(default)]
    pub inputs: BTreeMap<String, Located<InputSpec>>,
    /// `[node.outputs.NAME]`: every output the node publishes, with dtype and shape (default
    /// none).
    #[serde(default)]
    pub outputs: BTreeMap<String, Located<OutputSpec>>,
    /// `restart`: the restart policy (default: [`RestartSpec::default`], never restarted).
    #[serde(default)]
    pub restart: Option<Located<RestartSpec>>,
    /// `wake`: how the node waits for input (default `waitset`).
    #[serde(default)]
    pub wake: WakeMode,
    /// `align`: how several inputs are aligned by frame id (default: [`AlignSpec::default`]).
    #[serde(default)]
    pub align: Option<Located<AlignSpec>>,
    /// `contract`: ask the executable for its contract (`--contract`) when checking the graph
    /// (default `true`; `false` for a non-SDK executable, whose ports are then only what the
    /// graph declares).
    #[serde(default = "yes")]
    pub contract: bool,
    /// `host`: the `[hosts]` entry this node runs on (multi-host graphs; default
    /// `[graph] default_host`).
    #[serde(default)]
    pub host: Option<Located<String>>,
    /// In a host's view of a multi-host graph: a node of another host whose outputs arrive
    /// over Zenoh. It is not started here, and its inputs are not part of this view.
    #[serde(skip)]
    pub remote: bool,
}

fn yes() -> bool {
    true
}

impl NodeSpec {
    /// A node running `exec`, with every other key at its default (as if the file gave only
    /// `id` and `exec`).
    pub fn new(id: &str, exec: &str) -> NodeSpec {
        NodeSpec {
            id: Located::new(id.to_string()),
            exec: Located::new(exec.to_string()),
            python: None,
            args: vec![],
            env: BTreeMap::new(),
            params: BTreeMap::new(),
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            restart: None,
            wake: WakeMode::default(),
            align: None,
            contract: yes(),
            host: None,
            remote: false,
        }
    }

    /// The node's `restart` table, with the defaults where the file has none.
    pub fn restart(&self) -> RestartSpec {
        self.restart.as_deref().cloned().unwrap_or_default()
    }

    /// The node's `align` table, with the defaults where the file has none.
    pub fn align(&self) -> AlignSpec {
        self.align.as_deref().cloned().unwrap_or_default()
    }

    /// Source nodes have no connected inputs; `--frames N` limits what they emit.
    pub fn is_source(&self) -> bool {
        self.inputs.values().all(|i| i.0.from.is_none())
    }
}

/// How a consumer wakes up for new data.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WakeMode {
    /// Sleep on an iceoryx2 WaitSet until a producer's event arrives.
    #[default]
    Waitset,
    /// Busy-poll the subscribers: lowest latency, burns a core.
    Spin,
}

/// What happens when a consumer's queue is full.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Overflow {
    /// Lossless: the producer waits until the consumer has room (back-pressure).
    #[default]
    Block,
    /// Latest-only ring: the oldest queued frame is dropped (and counted).
    Latest,
}

/// An input's keys: the table form of a `[node.inputs]` entry.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InputTable {
    /// `from`: `"node/output"`; absent for an input that is declared but not connected.
    pub from: Option<Located<String>>,
    /// `queue`: frames the input's subscriber holds, 1–1024 (default 4).
    #[serde(default = "default_queue")]
    pub queue: usize,
    /// `overflow`: what a full queue does (default `block`, lossless).
    #[serde(default)]
    pub overflow: Overflow,
    /// `required`: a declared input without `from` fails the check unless this is `false`
    /// (default `true`).
    #[serde(default = "yes")]
    pub required: bool,
    /// `dtype`: expected element type(s), checked against the producer's output (default
    /// none: any).
    #[serde(default)]
    pub dtype: Option<DTypeSet>,
    /// `shape`: expected shape; symbolic dims match any extent, consistently within the node
    /// (default none: any).
    #[serde(default)]
    pub shape: Option<Vec<Dim>>,
    /// `max_age_ms`: frames acquired longer ago than this, ms, are dropped (and counted as
    /// expired) instead of delivered: a live graph's bound on how old a result may be built
    /// from (default none: no bound).
    #[serde(default)]
    pub max_age_ms: Option<u64>,
}

/// An input's `queue` when the file gives none: 4 frames.
pub(crate) fn default_queue() -> usize {
    4
}

impl InputTable {
    /// Every key at its default, connected to `from` (`"node/output"`): what the shorthand
    /// `name = "node/output"` means, built from the same defaults as a table.
    pub fn connected(from: &str) -> InputTable {
        let no_keys = de::value::MapDeserializer::<_, de::value::Error>::new(std::iter::empty::<(
            &str,
            &str,
        )>());
        let mut table =
            InputTable::deserialize(no_keys).expect("every input key but `from` has a default");
        table.from = Some(Located::new(from.to_string()));
        table
    }
}

/// An input: either the shorthand `name = "node/output"` or a table.
#[derive(Debug, Clone, Serialize)]
#[serde(transparent)]
pub struct InputSpec(pub InputTable);

impl<'de> Deserialize<'de> for InputSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = InputSpec;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("\"node/output\" or a table with `from`, `queue`, `overflow`")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<InputSpec, E> {
                Ok(InputSpec(InputTable::connected(v)))
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<InputSpec, A::Error> {
                InputTable::deserialize(de::value::MapAccessDeserializer::new(map)).map(InputSpec)
            }
        }
        d.deserialize_any(V)
    }
}

/// One `[node.outputs.NAME]` table: what the output carries, which its consumers are checked
/// against and its shared-memory segment is sized for.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// `dtype`: the element type (required).
    pub dtype: DType,
    /// `shape`: the extents, integers or symbols (required).
    pub shape: Vec<Dim>,
    /// `max_bytes`: upper bound of the payload for a symbolic shape, which sizes the
    /// shared-memory segment; ignored for a concrete shape (default none: the segment starts
    /// small and grows by powers of two).
    #[serde(default)]
    pub max_bytes: Option<usize>,
}

impl OutputSpec {
    /// Payload bytes when the shape is fully concrete (`Ok(None)` when it has symbols); a
    /// shape no sample can carry is an error.
    pub fn fixed_bytes(&self) -> Result<Option<usize>, PayloadSizeError> {
        let mut dims = Vec::with_capacity(self.shape.len());
        for d in &self.shape {
            match d {
                Dim::Fixed(v) => dims.push(*v),
                Dim::Symbol(_) => return Ok(None),
            }
        }
        self.dtype.payload_bytes(&dims).map(Some)
    }
}

/// One dimension: a fixed extent or a symbol (`"N"`) that matches any extent.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Dim {
    /// An extent.
    Fixed(u64),
    /// A symbol such as `"N"`: any extent, the same one wherever the symbol recurs in a node.
    Symbol(String),
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dim::Fixed(v) => write!(f, "{v}"),
            Dim::Symbol(s) => f.write_str(s),
        }
    }
}

/// `[a, b, "N"]`, as diagnostics print a shape.
pub fn shape_to_string(shape: &[Dim]) -> String {
    let dims: Vec<String> = shape.iter().map(Dim::to_string).collect();
    format!("[{}]", dims.join(", "))
}

/// One dtype or a list of acceptable dtypes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DTypeSet {
    /// Exactly this dtype (`dtype = "f32"`).
    One(DType),
    /// Any of these (`dtype = ["f32", "f64"]`).
    Any(Vec<DType>),
}

impl DTypeSet {
    /// Whether `d` is accepted.
    pub fn contains(&self, d: DType) -> bool {
        match self {
            DTypeSet::One(x) => *x == d,
            DTypeSet::Any(v) => v.contains(&d),
        }
    }
}

impl fmt::Display for DTypeSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DTypeSet::One(d) => write!(f, "{d}"),
            DTypeSet::Any(v) => {
                let names: Vec<&str> = v.iter().map(|d| d.name()).collect();
                write!(f, "one of [{}]", names.join(", "))
            }
        }
    }
}

/// `restart.policy`: when the supervisor starts an exited node again. A configuration error
/// (exit status 78) is never restarted, whatever the policy.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// `never` (the default): a clean exit ends the node, a failure fails the graph.
    #[default]
    Never,
    /// `on-failure`: after a non-zero exit or a signal, within the restart budget.
    OnFailure,
    /// `always`: after any exit, within the budget, except a clean one once the node has
    /// finished its stream or the graph drains to a frame limit.
    Always,
}

/// The `restart` table of a node: its policy and restart budget.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RestartSpec {
    /// `policy`: when to restart (default `never`).
    #[serde(default)]
    pub policy: RestartPolicy,
    /// `max_restarts`: restarts allowed within any `restart_window_s` (systemd's
    /// StartLimitBurst): a node that crashes now and then runs on, a crash loop fails the
    /// graph (default 5).
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// `restart_window_s`: the window `max_restarts` counts in, s (systemd's
    /// StartLimitIntervalSec; default 60).
    #[serde(default = "default_restart_window_s")]
    pub restart_window_s: u64,
    /// `backoff_ms`: first delay before a restart, ms; doubles with every consecutive restart
    /// and starts afresh after 30 s of running (default 100).
    #[serde(default = "default_backoff_ms")]
    pub backoff_ms: u64,
    /// `max_backoff_ms`: the longest the doubling backoff grows to, ms (default 5000).
    #[serde(default = "default_max_backoff_ms")]
    pub max_backoff_ms: u64,
}

fn default_max_restarts() -> u32 {
    5
}
fn default_restart_window_s() -> u64 {
    60
}
fn default_backoff_ms() -> u64 {
    100
}
fn default_max_backoff_ms() -> u64 {
    5000
}

impl Default for RestartSpec {
    fn default() -> Self {
        RestartSpec {
            policy: RestartPolicy::default(),
            max_restarts: default_max_restarts(),
            restart_window_s: default_restart_window_s(),
            backoff_ms: default_backoff_ms(),
            max_backoff_ms: default_max_backoff_ms(),
        }
    }
}

/// What a node with several inputs does when a partner frame never arrives.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlignPolicy {
    /// Discard the incomplete set (counted as unmatched).
    #[default]
    Drop,
    /// Deliver what arrived, flagged `PARTIAL_INPUTS`; missing inputs are absent.
    Partial,
}

/// The `align` table of a node with several inputs: how long a frame waits for its partners
/// and what happens then.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AlignSpec {
    /// `timeout_ms`: how long a frame waits for its partner frames, ms (default 200).
    #[serde(default = "default_align_timeout_ms")]
    pub timeout_ms: u64,
    /// `policy`: what happens when they do not arrive in time (default `drop`).
    #[serde(default)]
    pub policy: AlignPolicy,
}

fn default_align_timeout_ms() -> u64 {
    200
}

impl Default for AlignSpec {
    fn default() -> Self {
        AlignSpec {
            timeout_ms: default_align_timeout_ms(),
            policy: AlignPolicy::default(),
        }
    }
}
