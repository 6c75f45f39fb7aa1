//! The graph file (`graph.toml`) as data. Fields that a diagnostic may point at keep their
//! source span ([`Located`]), so every error can name its file, line and key.

pub use super::located::Located;
use crate::tensor::{DType, PayloadSizeError};
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    pub graph: Located<GraphMeta>,
    /// Machines of a graph split across hosts (none: everything runs on this one).
    #[serde(default)]
    pub hosts: BTreeMap<String, Located<HostSpec>>,
    #[serde(default)]
    pub node: Vec<Located<NodeSpec>>,
    /// Named delivery profiles (`gradeflow run --profile NAME`), like ROS 2's QoS presets.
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
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub queue: Option<usize>,
    #[serde(default)]
    pub overflow: Option<Overflow>,
    #[serde(default)]
    pub max_age_ms: Option<u64>,
    /// Per node id, keys that replace the profile's own for that node's inputs.
    #[serde(default)]
    pub node: BTreeMap<String, Located<InputOverrides>>,
}

/// Input keys a profile replaces.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InputOverrides {
    #[serde(default)]
    pub queue: Option<usize>,
    #[serde(default)]
    pub overflow: Option<Overflow>,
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

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GraphMeta {
    /// Namespaces the graph's shared-memory services: `gradeflow/<name>/...`.
    pub name: Located<String>,
    #[serde(default)]
    pub description: String,
    /// The host of nodes without `host` in a multi-host graph.
    #[serde(default)]
    pub default_host: Option<Located<String>>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    pub id: Located<String>,
    /// A workspace binary name, or a path (containing `/`) relative to the graph file.
    pub exec: Located<String>,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub env: BTreeMap<String, Located<String>>,
    #[serde(default)]
    pub params: BTreeMap<String, Located<toml::Value>>,
    #[serde(default)]
    pub inputs: BTreeMap<String, Located<InputSpec>>,
    #[serde(default)]
    pub outputs: BTreeMap<String, Located<OutputSpec>>,
    #[serde(default)]
    pub restart: Option<Located<RestartSpec>>,
    #[serde(default)]
    pub wake: WakeMode,
    #[serde(default)]
    pub align: Option<Located<AlignSpec>>,
    /// Ask the executable for its contract (`--contract`) when checking the graph.
    #[serde(default = "yes")]
    pub contract: bool,
    /// The `[hosts]` entry this node runs on (multi-host graphs).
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

    pub fn restart(&self) -> RestartSpec {
        self.restart.as_deref().cloned().unwrap_or_default()
    }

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

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InputTable {
    /// `"node/output"`; absent for an input that is declared but not connected.
    pub from: Option<Located<String>>,
    #[serde(default = "default_queue")]
    pub queue: usize,
    #[serde(default)]
    pub overflow: Overflow,
    /// A declared input without `from` fails the check unless it is optional.
    #[serde(default = "yes")]
    pub required: bool,
    /// Expected element type(s); checked against the producer's output.
    #[serde(default)]
    pub dtype: Option<DTypeSet>,
    /// Expected shape; symbolic dims match any extent, consistently within the node.
    #[serde(default)]
    pub shape: Option<Vec<Dim>>,
    /// Frames acquired longer ago than this are dropped (and counted as expired) instead
    /// of delivered: a live graph's bound on how old a result may be built from.
    #[serde(default)]
    pub max_age_ms: Option<u64>,
}

pub fn default_queue() -> usize {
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

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    pub dtype: DType,
    pub shape: Vec<Dim>,
    /// Upper bound of the payload for symbolic shapes (sizes the shared-memory segment).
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
    Fixed(u64),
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

pub fn shape_to_string(shape: &[Dim]) -> String {
    let dims: Vec<String> = shape.iter().map(Dim::to_string).collect();
    format!("[{}]", dims.join(", "))
}

/// One dtype or a list of acceptable dtypes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DTypeSet {
    One(DType),
    Any(Vec<DType>),
}

impl DTypeSet {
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

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    #[default]
    Never,
    OnFailure,
    Always,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RestartSpec {
    #[serde(default)]
    pub policy: RestartPolicy,
    /// Restarts allowed within any `restart_window_s` (systemd's StartLimitBurst): a node
    /// that crashes now and then runs on, a crash loop fails the graph.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// The window `max_restarts` counts in (systemd's StartLimitIntervalSec).
    #[serde(default = "default_restart_window_s")]
    pub restart_window_s: u64,
    /// First delay before a restart; doubles with every consecutive restart.
    #[serde(default = "default_backoff_ms")]
    pub backoff_ms: u64,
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

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AlignSpec {
    #[serde(default = "default_align_timeout_ms")]
    pub timeout_ms: u64,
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
