//! The graph as Graphviz DOT: one box per node (grouped in a cluster per host when the graph
//! spans hosts), one edge per connection labelled with the tensor type and the queue policy;
//! edges between hosts, which travel over Zenoh, are bold.

use super::spec::shape_to_string;
use super::{Graph, Overflow, split_port};
use std::fmt::Write;

/// The graph as a DOT document (`gradeflow graph`): latest-only edges are dashed.
pub fn to_dot(graph: &Graph) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph {:?} {{", graph.name());
    let _ = writeln!(s, "  rankdir=LR;");
    let _ = writeln!(
        s,
        "  node [shape=box, style=rounded, fontname=\"Helvetica\"];"
    );
    let _ = writeln!(s, "  edge [fontname=\"Helvetica\", fontsize=10];");
    let node_line = |n: &super::NodeSpec| {
        let id = &n.id;
        format!("{:?} [label={:?}];", id, format!("{id}\n{}", n.exec))
    };
    if graph.is_multi_host() {
        for host in graph.spec.hosts.keys() {
            let _ = writeln!(s, "  subgraph {:?} {{", format!("cluster_{host}"));
            let _ = writeln!(s, "    label={:?}; style=dashed;", format!("host {host}"));
            for n in graph
                .nodes()
                .filter(|n| graph.host_of(n) == Some(host.as_str()))
            {
                let _ = writeln!(s, "    {}", node_line(n));
            }
            let _ = writeln!(s, "  }}");
        }
    } else {
        for n in graph.nodes() {
            let _ = writeln!(s, "  {}", node_line(n));
        }
    }
    for n in graph.nodes() {
        for (iname, input) in &n.inputs {
            let spec = &input.0;
            let Some((src, port)) = spec.from.as_ref().and_then(|f| split_port(f)) else {
                continue;
            };
            let ty = graph
                .output(src, port)
                .map(|o| format!("{}{}", o.dtype, shape_to_string(&o.shape)))
                .unwrap_or_default();
            let policy = match spec.overflow {
                Overflow::Block => "lossless",
                Overflow::Latest => "latest",
            };
            let remote = graph
                .node(src)
                .is_some_and(|p| graph.host_of(p) != graph.host_of(n));
            let style = match (spec.overflow, remote) {
                (_, true) => ", style=bold",
                (Overflow::Latest, false) => ", style=dashed",
                (Overflow::Block, false) => "",
            };
            let _ = writeln!(
                s,
                "  {:?} -> {:?} [label={:?}{style}];",
                src,
                n.id,
                format!("{port} → {iname}\n{ty}\n{policy} q={}", spec.queue)
            );
        }
    }
    s.push_str("}\n");
    s
}
