//! Graph files: parsing with source locations, validation, DOT output.

pub mod check;
pub mod diag;
pub mod dot;
pub mod edit;
pub mod exec;
pub mod hosts;
pub mod located;
pub mod profile;
pub mod spec;
pub mod validation;

pub use diag::{Diagnostic, Diagnostics, Severity};
pub use edit::{DeriveError, DerivedGraph, EditError};
pub use located::Located;
pub use spec::{
    AlignPolicy, AlignSpec, Dim, GraphSpec, HostSpec, InputTable, NodeSpec, OutputSpec, Overflow,
    RestartPolicy, RestartSpec, WakeMode,
};

use diag::Reporter;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Why a graph file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    /// The file could not be read.
    #[error("cannot read graph file {}: {source}", path.display())]
    Io {
        /// The graph file as given.
        path: PathBuf,
        /// What reading it failed with.
        source: std::io::Error,
    },
    /// The file was read but refused: every error found, with its line and key.
    #[error("{0}")]
    Invalid(Diagnostics),
}

/// A parsed graph file whose structure has been validated.
#[derive(Debug, Clone)]
pub struct Graph {
    /// The graph file; relative paths in it ([`Graph::dir`]) resolve against its directory.
    pub path: PathBuf,
    /// The file's text, which diagnostics point into.
    pub source: String,
    /// The file as data; the edit API ([`edit`]) changes it in place.
    pub spec: GraphSpec,
    /// Warnings found while loading (errors make loading fail).
    pub warnings: Diagnostics,
    /// For a multi-host graph, the host whose view this is ([`Graph::view_for`]).
    pub host: Option<String>,
    /// The delivery profile applied ([`Graph::with_profile`]).
    pub profile: Option<String>,
    /// Node id → position in `spec.node`, built on first lookup so that resolving every
    /// edge of a large graph stays linear.
    index: OnceLock<HashMap<String, usize>>,
}

/// One consumer of an output: the node, its input name, and the input's settings.
pub struct Consumer<'g> {
    /// The consuming node.
    pub node: &'g NodeSpec,
    /// The input of that node the output is connected to.
    pub input: &'g str,
    /// That input's queue, overflow, dtype and shape keys.
    pub spec: &'g InputTable,
}

impl Graph {
    /// Read, parse and check the structure of the graph file at `path` ([`Graph::parse`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Graph, GraphError> {
        let path = path.as_ref();
        let source = std::fs::read_to_string(path).map_err(|source| GraphError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Graph::parse(path, source).map_err(GraphError::Invalid)
    }

    /// Parse and check the structure (everything that needs no executable).
    pub fn parse(path: impl AsRef<Path>, source: String) -> Result<Graph, Diagnostics> {
        let path = path.as_ref().to_path_buf();
        let spec = parse_spec(&path, &source)?;
        let mut graph = Graph {
            path,
            source,
            spec,
            warnings: Diagnostics::default(),
            host: None,
            profile: None,
            index: OnceLock::new(),
        };
        let diags = check::check_structure(&graph);
        if diags.has_errors() {
            return Err(diags);
        }
        graph.warnings = diags;
        Ok(graph)
    }

    /// The graph's name (`[graph] name`), which namespaces its shared-memory services.
    pub fn name(&self) -> &str {
        &self.spec.graph.name
    }

    /// Directory that relative paths in the file are resolved against.
    pub fn dir(&self) -> &Path {
        self.path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
    }

    /// Every node, in the file's `[[node]]` order.
    pub fn nodes(&self) -> impl Iterator<Item = &NodeSpec> {
        self.spec.node.iter().map(|n| &**n)
    }

    /// The node with this id (the first one, if the file repeats an id).
    pub fn node(&self, id: &str) -> Option<&NodeSpec> {
        self.position(id).map(|i| &*self.spec.node[i])
    }

    /// Where the node with this id is in the file's `[[node]]` list.
    pub fn position(&self, id: &str) -> Option<usize> {
        let index = self.index.get_or_init(|| {
            let mut index = HashMap::with_capacity(self.spec.node.len());
            for (i, n) in self.nodes().enumerate() {
                index.entry((*n.id).clone()).or_insert(i);
            }
            index
        });
        index.get(id).copied()
    }

    /// Output `output` of node `node`, as the graph declares it.
    pub fn output(&self, node: &str, output: &str) -> Option<&OutputSpec> {
        self.node(node)?.outputs.get(output).map(|o| &**o)
    }

    /// Every input connected to `node/output`.
    pub fn consumers(&self, node: &str, output: &str) -> Vec<Consumer<'_>> {
        let mut out = vec![];
        for n in self.nodes() {
            for (name, input) in &n.inputs {
                let spec = &input.0;
                if let Some(from) = &spec.from
                    && split_port(from) == Some((node, output))
                {
                    out.push(Consumer {
                        node: n,
                        input: name,
                        spec,
                    });
                }
            }
        }
        out
    }

    pub(crate) fn reporter(&self) -> Reporter<'_> {
        Reporter::new(&self.path, &self.source)
    }
}

/// `"node/output"` → `("node", "output")`.
pub fn split_port(s: &str) -> Option<(&str, &str)> {
    let (n, o) = s.split_once('/')?;
    (!n.is_empty() && !o.is_empty() && !o.contains('/')).then_some((n, o))
}

fn parse_spec(path: &Path, source: &str) -> Result<GraphSpec, Diagnostics> {
    let mut rep = Reporter::new(path, source);
    let de = match toml::Deserializer::parse(source) {
        Ok(de) => de,
        Err(e) => {
            let span = e.span().unwrap_or(0..0);
            rep.error(span.clone(), key_at(source, span.start), e.message());
            return Err(rep.out);
        }
    };
    match serde_path_to_error::deserialize::<_, GraphSpec>(de) {
        Ok(spec) => Ok(spec),
        Err(e) => {
            let span = e.inner().span().unwrap_or(0..0);
            let message = e.inner().message();
            let key = match serde_key(e.path(), message) {
                Some(k) => k,
                None => key_at(source, span.start),
            };
            rep.error(span, key, message);
            Err(rep.out)
        }
    }
}

/// The key of a deserialisation error as the file spells it (`node[0].exec`), or `None`
/// at the top level. `Spanned<T>` shows up in serde's path as a private field, which is
/// left out; a missing field is named, since the path stops at the table that lacks it.
fn serde_key(path: &serde_path_to_error::Path, message: &str) -> Option<String> {
    use serde_path_to_error::Segment;
    let mut key = String::new();
    for segment in path.iter() {
        match segment {
            Segment::Seq { index } => key.push_str(&format!("[{index}]")),
            Segment::Map { key: k } | Segment::Enum { variant: k } => {
                if k.starts_with("$__serde") {
                    continue;
                }
                if !key.is_empty() {
                    key.push('.');
                }
                key.push_str(k);
            }
            Segment::Unknown => {}
        }
    }
    if let Some(field) = message
        .strip_prefix("missing field `")
        .and_then(|m| m.split('`').next())
    {
        if !key.is_empty() {
            key.push('.');
        }
        key.push_str(field);
    }
    (!key.is_empty()).then_some(key)
}

/// Best-effort key name for a syntax error: the enclosing table header plus the key on that line.
fn key_at(source: &str, offset: usize) -> String {
    let offset = offset.min(source.len());
    let line_start = source[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = source[line_start..].lines().next().unwrap_or("");
    let table = source[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.starts_with('['));
    match (table, key) {
        (Some(t), Some(k)) => format!("{t}.{k}"),
        (Some(t), None) => t,
        (None, Some(k)) => k,
        (None, None) => "<file>".into(),
    }
}
