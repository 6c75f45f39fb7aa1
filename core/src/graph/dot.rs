//! The graph as Graphviz DOT: one box per node, one edge per connection labelled with the
//! tensor type and the queue policy.

use super::spec::shape_to_string;
use super::{Graph, Overflow, split_port};
use std::fmt::Write;

pub fn to_dot(graph: &Graph) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph {:?} {{", graph.name());
    let _ = writeln!(s, "  rankdir=LR;");
    let _ = writeln!(
        s,
        "  node [shape=box, style=rounded, fontname=\"Helvetica\"];"
    );
    let _ = writeln!(s, "  edge [fontname=\"Helvetica\", fontsize=10];");
    for n in graph.nodes() {
        let id = n.id.get_ref();
        let _ = writeln!(
            s,
            "  {:?} [label={:?}];",
            id,
            format!("{id}\n{}", n.exec.get_ref())
        );
    }
    for n in graph.nodes() {
        for (iname, input) in &n.inputs {
            let spec = &input.get_ref().0;
            let Some((src, port)) = spec.from.as_ref().and_then(|f| split_port(f.get_ref())) else {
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
            let style = if spec.overflow == Overflow::Latest {
                ", style=dashed"
            } else {
                ""
            };
            let _ = writeln!(
                s,
                "  {:?} -> {:?} [label={:?}{style}];",
                src,
                n.id.get_ref(),
                format!("{port} → {iname}\n{ty}\n{policy} q={}", spec.queue)
            );
        }
    }
    s.push_str("}\n");
    s
}
