//! Editing a graph in code: how `record`, `replay`, `view`, `eval` and host splitting derive
//! the graph they run from the one a user wrote, through the same typed model the checker
//! reads instead of through TOML tables.
//!
//! Edited values carry no source position. A derived graph runs from a file of its own
//! ([`Graph::derive`]), written beside the original so its relative paths still resolve, and
//! checked like any graph file before anything starts.

use super::spec::{InputSpec, InputTable, NodeSpec};
use super::{Graph, GraphError, Located, split_port};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Why an edit was refused; the graph is left as it was.
#[derive(Debug, thiserror::Error)]
pub enum EditError {
    /// [`Graph::add_node`] with an id the graph already has.
    #[error("the graph already has a node {0:?}")]
    DuplicateNode(String),
    /// No node has this id.
    #[error("the graph has no node {0:?}")]
    UnknownNode(String),
    /// A port reference that is not `node/output`.
    #[error("{0:?} is not `node/output`")]
    BadPort(String),
    /// The `node/output` reference names no declared output.
    #[error("the graph has no output {0:?}")]
    UnknownOutput(String),
    /// Params that do not serialise to a TOML table ([`Graph::set_params`]).
    #[error("param {key:?} of node {node:?}: {message}")]
    Param {
        /// The node whose params were being set.
        node: String,
        /// The key that failed (`params` for the whole table).
        key: String,
        /// What serialising them failed with.
        message: String,
    },
}

/// Why [`Graph::derive`] failed.
#[derive(Debug, thiserror::Error)]
pub enum DeriveError {
    /// The derived file could not be written.
    #[error("cannot write the derived graph {}: {source}", path.display())]
    Write {
        /// The file that was being written.
        path: PathBuf,
        /// What writing it failed with.
        source: std::io::Error,
    },
    /// The edited graph does not serialise to TOML.
    #[error("cannot write the derived graph: {0}")]
    Serialize(#[from] toml::ser::Error),
    /// The derived file was written but does not load: the edits made an invalid graph.
    #[error(transparent)]
    Invalid(#[from] GraphError),
}

impl Graph {
    /// Append `node`; its id must be new.
    pub fn add_node(&mut self, node: NodeSpec) -> Result<&mut NodeSpec, EditError> {
        if self.node(&node.id).is_some() {
            return Err(EditError::DuplicateNode(node.id.to_string()));
        }
        self.spec.node.push(Located::new(node));
        self.edited();
        Ok(self.spec.node.last_mut().expect("just pushed"))
    }

    /// Replace the node with `node`'s id, keeping its place in the file.
    pub fn replace_node(&mut self, node: NodeSpec) -> Result<(), EditError> {
        let i = self
            .position(&node.id)
            .ok_or_else(|| EditError::UnknownNode(node.id.to_string()))?;
        self.spec.node[i] = Located::new(node);
        Ok(())
    }

    /// Keep only the nodes `keep` accepts.
    pub fn retain_nodes(&mut self, mut keep: impl FnMut(&NodeSpec) -> bool) {
        self.spec.node.retain(|n| keep(n));
        self.edited();
    }

    /// The node with this id, to edit in place.
    pub fn node_mut(&mut self, id: &str) -> Result<&mut NodeSpec, EditError> {
        let i = self
            .position(id)
            .ok_or_else(|| EditError::UnknownNode(id.to_string()))?;
        Ok(&mut self.spec.node[i])
    }

    /// An id starting with `want` that no node has yet (`want`, `want1`, `want2`, …).
    pub fn free_id(&self, want: &str) -> String {
        (0..)
            .map(|i| match i {
                0 => want.to_string(),
                i => format!("{want}{i}"),
            })
            .find(|id| self.node(id).is_none())
            .expect("some id is free")
    }

    /// Connect output `from` (`node/output`) to input `input` of node `to`, with every input
    /// key at its default; the returned table sets the others.
    pub fn connect(
        &mut self,
        from: &str,
        to: &str,
        input: &str,
    ) -> Result<&mut InputTable, EditError> {
        let (producer, output) =
            split_port(from).ok_or_else(|| EditError::BadPort(from.to_string()))?;
        if self.output(producer, output).is_none() {
            return Err(EditError::UnknownOutput(from.to_string()));
        }
        let node = self.node_mut(to)?;
        let entry = node
            .inputs
            .entry(input.to_string())
            .or_insert_with(|| Located::new(InputSpec(InputTable::connected(from))));
        **entry = InputSpec(InputTable::connected(from));
        Ok(&mut entry.0)
    }

    /// Set param `key` of node `node`.
    pub fn set_param(
        &mut self,
        node: &str,
        key: &str,
        value: impl Into<toml::Value>,
    ) -> Result<(), EditError> {
        self.node_mut(node)?
            .params
            .insert(key.to_string(), Located::new(value.into()));
        Ok(())
    }

    /// Set every field of `params` (a struct that serialises to a table) as a param of `node`.
    pub fn set_params(&mut self, node: &str, params: &impl Serialize) -> Result<(), EditError> {
        let error = |message: String| EditError::Param {
            node: node.to_string(),
            key: "params".into(),
            message,
        };
        let table = match toml::Value::try_from(params).map_err(|e| error(e.to_string()))? {
            toml::Value::Table(t) => t,
            other => return Err(error(format!("not a table: {other}"))),
        };
        for (key, value) in table {
            self.set_param(node, &key, value)?;
        }
        Ok(())
    }

    /// The graph as a graph file.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(&self.spec)
    }

    /// Write this graph beside its file as a hidden graph named for `purpose` (`record`,
    /// `eval`, …) and load it back, checked like any graph file. The file is removed when
    /// the returned graph is dropped.
    pub fn derive(&self, purpose: &str) -> Result<DerivedGraph, DeriveError> {
        let stem = self
            .path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let path = self
            .dir()
            .join(format!(".{stem}.{purpose}.{}.toml", std::process::id()));
        let text = format!(
            "# Derived from {} by `gradeflow {purpose}`; removed when the run ends.\n{}",
            self.path.display(),
            self.to_toml()?
        );
        std::fs::write(&path, text).map_err(|source| DeriveError::Write {
            path: path.clone(),
            source,
        })?;
        let file = DerivedFile(path);
        let graph = Graph::load(&file.0)?;
        Ok(DerivedGraph { graph, _file: file })
    }

    /// Lookups by id are rebuilt after an edit that moves nodes.
    fn edited(&mut self) {
        self.index = Default::default();
    }
}

/// A graph [`Graph::derive`]d from another, alive as long as its file.
pub struct DerivedGraph {
    graph: Graph,
    _file: DerivedFile,
}

impl std::ops::Deref for DerivedGraph {
    type Target = Graph;
    fn deref(&self) -> &Graph {
        &self.graph
    }
}

struct DerivedFile(PathBuf);

impl Drop for DerivedFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

impl DerivedGraph {
    /// The derived graph file, which is removed when this is dropped.
    pub fn path(&self) -> &Path {
        &self.graph.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRAPH: &str = r#"
[graph]
name = "g"
[[node]]
id = "src"
exec = "gradeflow-tick"
params = { rate_hz = 5.0 }
[node.outputs.tick]
dtype = "u64"
shape = [1]
[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { a = "src/tick" }
"#;

    fn graph() -> Graph {
        Graph::parse("edit.toml", GRAPH.to_string()).unwrap()
    }

    #[test]
    fn edits_round_trip_through_a_graph_file() {
        let mut g = graph();
        let id = g.free_id("sink");
        assert_eq!(id, "sink1");
        g.add_node(NodeSpec::new(&id, "gradeflow-sink")).unwrap();
        let input = g.connect("src/tick", &id, "in").unwrap();
        input.queue = 9;
        g.set_param(&id, "report", "r.json").unwrap();
        g.set_param("src", "rate_hz", 20.0).unwrap();

        let again = Graph::parse("again.toml", g.to_toml().unwrap()).unwrap();
        let added = again.node("sink1").unwrap();
        assert_eq!(added.inputs["in"].0.queue, 9);
        assert_eq!(
            added.inputs["in"].0.from.as_ref().unwrap().as_str(),
            "src/tick"
        );
        assert_eq!(added.params["report"].as_str(), Some("r.json"));
        assert_eq!(
            again.node("src").unwrap().params["rate_hz"].as_float(),
            Some(20.0)
        );
        assert_eq!(again.consumers("src", "tick").len(), 2);
        // The original's keys survive: the output, its declared shape, the shorthand input.
        assert_eq!(again.output("src", "tick").unwrap().shape.len(), 1);
        assert_eq!(again.node("sink").unwrap().inputs["a"].0.queue, 4);
    }

    #[test]
    fn edits_that_break_the_graph_are_refused() {
        let mut g = graph();
        assert!(matches!(
            g.add_node(NodeSpec::new("src", "x")),
            Err(EditError::DuplicateNode(_))
        ));
        assert!(matches!(
            g.connect("src/nope", "sink", "b"),
            Err(EditError::UnknownOutput(_))
        ));
        assert!(matches!(
            g.connect("src", "sink", "b"),
            Err(EditError::BadPort(_))
        ));
        assert!(matches!(
            g.set_param("ghost", "x", 1),
            Err(EditError::UnknownNode(_))
        ));
    }

    #[test]
    fn a_derived_graph_lives_beside_its_original_until_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.toml");
        std::fs::write(&path, GRAPH).unwrap();
        let mut g = Graph::load(&path).unwrap();
        g.set_param("src", "rate_hz", 7.0).unwrap();
        let derived = g.derive("test").unwrap();
        assert_eq!(derived.dir(), dir.path());
        assert_eq!(
            derived.node("src").unwrap().params["rate_hz"].as_float(),
            Some(7.0)
        );
        let file = derived.path().to_path_buf();
        assert!(file.exists());
        drop(derived);
        assert!(!file.exists());
    }
}
