//! Multi-host graphs: which host runs which node, and one host's view of the graph.
//!
//! A host's view keeps its own nodes and adds the two ends of its Zenoh links:
//! - `@export` ([`EXPORT_NODE`], the `gradeflow-bridge` binary) consumes every local output
//!   that another host reads and serves it on this host's endpoint;
//! - `@import` ([`IMPORT_NODE`], `gradeflow-bridge-import`) subscribes to the remote outputs
//!   this host reads and publishes them into local shared memory under their producers'
//!   names, so local consumers cannot tell a remote producer from a local one.
//!
//! Producers of those remote outputs stay in the view as `remote` nodes (declared ports,
//! nothing started). Every process of a host builds the same view from the same file, so
//! they derive the same iceoryx2 services; the view's services live under
//! `gradeflow/<graph>@<host>/…`, so two hosts of one graph may even share a machine.

use super::located::Located;
use super::spec::{NodeSpec, RestartPolicy, RestartSpec};
use super::{Graph, split_port};
use std::collections::BTreeMap;

/// Id of the export node a host's view adds (it serves this host's outputs that other hosts read).
pub const EXPORT_NODE: &str = "@export";
/// Id of the import node a host's view adds (it publishes the remote outputs this host reads).
pub const IMPORT_NODE: &str = "@import";
/// Binary the export node runs.
pub const EXPORT_EXEC: &str = "gradeflow-bridge";
/// Binary the import node runs.
pub const IMPORT_EXEC: &str = "gradeflow-bridge-import";

impl Graph {
    /// Whether the graph declares `[hosts]`.
    pub fn is_multi_host(&self) -> bool {
        !self.spec.hosts.is_empty()
    }

    /// The host this view is of (`None` for a single-host graph).
    pub fn host(&self) -> Option<&str> {
        self.host.as_deref()
    }

    /// The host `node` runs on: its `host`, else `[graph].default_host`.
    pub fn host_of<'a>(&'a self, node: &'a NodeSpec) -> Option<&'a str> {
        node.host
            .as_ref()
            .or(self.spec.graph.default_host.as_ref())
            .map(|h| h.as_str())
    }

    /// Namespace of this view's iceoryx2 services and nodes.
    pub fn shm_namespace(&self) -> String {
        match &self.host {
            Some(h) => format!("{}@{h}", self.name()),
            None => self.name().to_string(),
        }
    }

    /// The graph as `host` runs it (`None`: the default host). A single-host graph is its
    /// own view.
    pub fn view_for(self, host: Option<&str>) -> Result<Graph, String> {
        if !self.is_multi_host() {
            return match host {
                Some(h) => Err(format!(
                    "{}: --host {h:?} given, but the graph declares no [hosts]",
                    self.path.display()
                )),
                None => Ok(self),
            };
        }
        let host = match host {
            Some(h) => h.to_string(),
            None => self
                .spec
                .graph
                .default_host
                .as_ref()
                .map(|h| h.to_string())
                .ok_or_else(|| {
                    format!(
                        "{}: the graph spans hosts ({}); pass --host or set [graph].default_host",
                        self.path.display(),
                        self.spec
                            .hosts
                            .keys()
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })?,
        };
        if !self.spec.hosts.contains_key(&host) {
            return Err(format!(
                "{}: no host {host:?} in [hosts] ({})",
                self.path.display(),
                self.spec
                    .hosts
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        Ok(self.local_view(&host))
    }

    fn local_view(&self, host: &str) -> Graph {
        let local = |n: &NodeSpec| self.host_of(n) == Some(host);
        // Ports crossing hosts, with the deepest queue any consumer asked for.
        let mut exports: BTreeMap<String, (usize, Vec<String>)> = BTreeMap::new();
        let mut imports: BTreeMap<String, String> = BTreeMap::new(); // port -> producer host
        for n in self.nodes() {
            for input in n.inputs.values() {
                let table = &input.0;
                let Some(from) = &table.from else { continue };
                let Some((src, _)) = split_port(from) else {
                    continue;
                };
                let Some(producer) = self.node(src) else {
                    continue;
                };
                let (p_local, c_local) = (local(producer), local(n));
                if p_local && !c_local {
                    let (q, hosts) = exports.entry(from.to_string()).or_default();
                    *q = (*q).max(table.queue);
                    let h = self.host_of(n).unwrap_or_default().to_string();
                    if !hosts.contains(&h) {
                        hosts.push(h);
                    }
                } else if !p_local && c_local {
                    let h = self.host_of(producer).unwrap_or_default().to_string();
                    imports.insert(from.to_string(), h);
                }
            }
        }
        let imported_nodes: Vec<&str> = imports
            .keys()
            .filter_map(|p| split_port(p).map(|(n, _)| n))
            .collect();
        let mut view = self.clone();
        view.retain_nodes(|n| local(n) || imported_nodes.contains(&n.id.as_str()));
        for n in &mut view.spec.node {
            if !local(n) {
                n.remote = true;
                n.inputs.clear();
            }
        }
        let host_spec = &self.spec.hosts[host];
        if !exports.is_empty() {
            let export = view
                .add_node(link_node(EXPORT_NODE, EXPORT_EXEC, host))
                .expect("`@` is not allowed in node ids");
            export
                .params
                .insert("link".into(), Located::new(true.into()));
            if let Some(e) = &host_spec.endpoint {
                let listen = vec![toml::Value::String(e.to_string())];
                export
                    .params
                    .insert("listen".into(), Located::new(listen.into()));
            }
            let importers: toml::Table = exports
                .iter()
                .map(|(port, (_, hosts))| (port.clone(), hosts.clone().into()))
                .collect();
            export
                .params
                .insert("importers".into(), Located::new(importers.into()));
            for (port, (queue, _)) in &exports {
                let input = view
                    .connect(port, EXPORT_NODE, port)
                    .expect("an exported port is a declared output");
                input.queue = *queue;
                input.required = false;
            }
        }
        if !imports.is_empty() {
            let mut endpoints: Vec<String> = vec![];
            for h in imports.values() {
                if let Some(e) = self.spec.hosts.get(h).and_then(|s| s.endpoint.as_ref())
                    && !endpoints.contains(e)
                {
                    endpoints.push(e.to_string());
                }
            }
            let import = view
                .add_node(link_node(IMPORT_NODE, IMPORT_EXEC, host))
                .expect("`@` is not allowed in node ids");
            let ports: Vec<String> = imports.keys().cloned().collect();
            import
                .params
                .insert("imports".into(), Located::new(ports.into()));
            import
                .params
                .insert("connect".into(), Located::new(endpoints.into()));
        }
        if let Some(c) = &host_spec.zenoh_config {
            for id in [EXPORT_NODE, IMPORT_NODE] {
                if let Ok(link) = view.node_mut(id) {
                    let config = toml::Value::String(c.to_string());
                    link.params
                        .insert("zenoh_config".into(), Located::new(config));
                }
            }
        }
        view.host = Some(host.to_string());
        view
    }
}

/// One end of a host's Zenoh links, restarted like any node that fails.
fn link_node(id: &str, exec: &str, host: &str) -> NodeSpec {
    let mut node = NodeSpec::new(id, exec);
    node.host = Some(Located::new(host.to_string()));
    node.restart = Some(Located::new(RestartSpec {
        policy: RestartPolicy::OnFailure,
        ..RestartSpec::default()
    }));
    node
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPLIT: &str = r#"
[graph]
name = "g"
default_host = "robot"
[hosts.robot]
endpoint = "tcp/127.0.0.1:7447"
[hosts.gpu]
endpoint = "tcp/127.0.0.1:7448"
[[node]]
id = "src"
exec = "gradeflow-tick"
[node.outputs.tick]
dtype = "u64"
shape = [1]
[[node]]
id = "heavy"
host = "gpu"
exec = "gradeflow-passthrough"
inputs = { in = { from = "src/tick", queue = 7 } }
[node.outputs.out]
dtype = "u64"
shape = [1]
[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { a = "heavy/out", b = "src/tick" }
"#;

    fn ids(g: &Graph) -> Vec<(String, bool)> {
        g.nodes().map(|n| ((*n.id).clone(), n.remote)).collect()
    }

    #[test]
    fn each_host_sees_its_nodes_their_remote_producers_and_its_link_ends() {
        let g = Graph::parse("split.toml", SPLIT.to_string()).unwrap();
        let robot = g.clone().view_for(None).unwrap();
        assert_eq!(robot.shm_namespace(), "g@robot");
        assert_eq!(
            ids(&robot),
            [
                ("src", false),
                ("heavy", true),
                ("sink", false),
                (EXPORT_NODE, false),
                (IMPORT_NODE, false)
            ]
            .map(|(i, r)| (i.to_string(), r))
        );
        // The local sink is the only graph consumer of src/tick besides the export.
        assert_eq!(robot.consumers("src", "tick").len(), 2);
        let export = robot.node(EXPORT_NODE).unwrap();
        assert_eq!(export.inputs["src/tick"].0.queue, 7);
        assert_eq!(
            export.params["importers"].to_string(),
            r#"{ "src/tick" = ["gpu"] }"#
        );
        let import = robot.node(IMPORT_NODE).unwrap();
        assert_eq!(
            import.params["connect"].to_string(),
            r#"["tcp/127.0.0.1:7448"]"#
        );

        let gpu = g.clone().view_for(Some("gpu")).unwrap();
        assert_eq!(gpu.shm_namespace(), "g@gpu");
        assert!(
            gpu.node("sink").is_none(),
            "nodes no one here reads are left out"
        );
        assert!(gpu.node("src").unwrap().remote);
        assert!(gpu.node("src").unwrap().inputs.is_empty());
        assert_eq!(gpu.consumers("src", "tick").len(), 1);
        assert!(g.clone().view_for(Some("moon")).is_err());

        let dot = crate::graph::dot::to_dot(&g);
        assert!(dot.contains("subgraph \"cluster_gpu\""), "{dot}");
        assert!(
            dot.contains(
                "\"src\" -> \"heavy\" [label=\"tick → in\\nu64[1]\\nlossless q=7\", style=bold]"
            ),
            "{dot}"
        );
    }

    #[test]
    fn a_single_host_graph_is_its_own_view() {
        let text = SPLIT
            .replace("default_host = \"robot\"", "")
            .replace("host = \"gpu\"\n", "");
        let text = text.split("[hosts.robot]").next().unwrap().to_string()
            + &text[text.find("[[node]]").unwrap()..];
        let g = Graph::parse("one.toml", text).unwrap();
        assert_eq!(g.shm_namespace(), "g");
        assert!(g.clone().view_for(Some("gpu")).is_err());
        let v = g.view_for(None).unwrap();
        assert_eq!(v.host(), None);
        assert_eq!(v.spec.node.len(), 3);
    }
}
