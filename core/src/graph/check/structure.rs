//! The rules that need only the graph file: names, connections, hosts, delivery keys,
//! declared port types on both ends of every edge, and cycles.

use crate::graph::diag::Reporter;
use crate::graph::spec::{DTypeSet, Dim, NodeSpec, OutputSpec, shape_to_string};
use crate::graph::{Diagnostics, Graph, split_port};
use crate::shape::{Symbolic, fit};
use crate::tensor::{MAX_PAYLOAD_BYTES, MAX_RANK};
use std::collections::HashMap;

/// Environment variables the supervisor sets; a graph may not override them.
pub const RESERVED_ENV_PREFIX: &str = "GRADEFLOW_";
const MAX_QUEUE: usize = 1024;

fn valid_ident(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

const IDENT_RULE: &str = "use 1-64 characters from [A-Za-z0-9_-]";

/// Every rule that needs only the file (names and ids, references, dtypes and shapes between
/// declared ports, queue, restart and align keys, reserved env, hosts, profiles, cycles):
/// what [`Graph::parse`] runs before it accepts a graph.
pub fn check_structure(graph: &Graph) -> Diagnostics {
    let mut rep = graph.reporter();
    let meta = &graph.spec.graph;
    let name = &meta.name;
    if !valid_ident(name) {
        rep.error(
            name.span(),
            "graph.name",
            format!("invalid graph name {:?}: {IDENT_RULE}", name),
        );
    }
    if graph.spec.node.is_empty() {
        rep.error(
            meta.span(),
            "node",
            "the graph has no nodes: add a [[node]] table",
        );
    }

    check_profiles(graph, &mut rep);
    let mut first_seen: HashMap<&str, Option<std::ops::Range<usize>>> = HashMap::new();
    for node in &graph.spec.node {
        let n = node;
        let id = n.id.as_str();
        let key = format!("node.{id}");
        if !valid_ident(id) {
            rep.error(
                n.id.span(),
                format!("{key}.id"),
                format!("invalid node id {id:?}: {IDENT_RULE}"),
            );
        }
        if let Some(first) = first_seen.get(id) {
            let first = match first {
                Some(span) => format!(
                    "line {}",
                    crate::graph::diag::line_col(&graph.source, span.start).0
                ),
                None => "a node the graph was edited to have".to_string(),
            };
            rep.error(
                n.id.span(),
                format!("{key}.id"),
                format!("duplicate node id {id:?} (first defined on {first})"),
            );
        } else {
            first_seen.insert(id, n.id.span());
        }
        if n.exec.trim().is_empty() {
            rep.error(n.exec.span(), format!("{key}.exec"), "`exec` is empty");
        }
        for (k, v) in &n.env {
            if k.starts_with(RESERVED_ENV_PREFIX) {
                rep.error(
                    v.span(),
                    format!("{key}.env.{k}"),
                    format!("{RESERVED_ENV_PREFIX}* variables are set by the supervisor"),
                );
            }
        }
        for (oname, out) in &n.outputs {
            check_output(
                &mut rep,
                &format!("{key}.outputs.{oname}"),
                oname,
                out,
                out.span(),
            );
        }
        check_inputs(graph, &mut rep, n, &key);
        if let Some(r) = &n.restart {
            let spec = r;
            if spec.restart_window_s == 0 {
                rep.error(
                    r.span(),
                    format!("{key}.restart.restart_window_s"),
                    "restart_window_s must be at least 1: max_restarts counts the restarts within it",
                );
            }
            if spec.backoff_ms > spec.max_backoff_ms {
                rep.error(
                    r.span(),
                    format!("{key}.restart.backoff_ms"),
                    format!(
                        "backoff_ms ({}) exceeds max_backoff_ms ({})",
                        spec.backoff_ms, spec.max_backoff_ms
                    ),
                );
            }
        }
        if let Some(a) = &n.align
            && !(1..=60_000).contains(&a.timeout_ms)
        {
            rep.error(
                a.span(),
                format!("{key}.align.timeout_ms"),
                "timeout_ms must be between 1 and 60000",
            );
        }
    }
    check_cycles(graph, &mut rep);
    check_hosts(graph, &mut rep);
    rep.out
}

/// Every node runs on a declared host, and every host another one reads from has an
/// endpoint to connect to.
fn check_hosts(graph: &Graph, rep: &mut Reporter) {
    let hosts = &graph.spec.hosts;
    for (name, h) in hosts {
        if !valid_ident(name) {
            rep.error(
                h.span(),
                format!("hosts.{name}"),
                format!("invalid host name {name:?}: {IDENT_RULE}"),
            );
        }
    }
    let declared = || hosts.keys().cloned().collect::<Vec<_>>().join(", ");
    if let Some(d) = &graph.spec.graph.default_host
        && !hosts.contains_key(d.as_str())
    {
        rep.error(
            d.span(),
            "graph.default_host",
            format!("no host {:?} in [hosts] ({})", d, declared()),
        );
    }
    for n in graph.nodes() {
        let key = format!("node.{}", n.id);
        if let Some(h) = &n.host
            && !hosts.contains_key(h.as_str())
        {
            let why = if hosts.is_empty() {
                "the graph declares no [hosts]".to_string()
            } else {
                format!("[hosts] declares {}", declared())
            };
            rep.error(
                h.span(),
                format!("{key}.host"),
                format!("unknown host {:?}: {why}", h),
            );
            continue;
        }
        if !hosts.is_empty() && graph.host_of(n).is_none() {
            rep.error(
                n.id.span(),
                format!("{key}.host"),
                "the graph spans hosts: give the node a `host` or set [graph].default_host",
            );
            continue;
        }
        for (iname, input) in &n.inputs {
            let Some(from) = &input.0.from else {
                continue;
            };
            let Some(producer) = split_port(from).and_then(|(p, _)| graph.node(p)) else {
                continue;
            };
            let (ph, ch) = (graph.host_of(producer), graph.host_of(n));
            if let Some(ph) = ph
                && ph != ch.unwrap_or_default()
                && hosts.get(ph).is_some_and(|h| h.endpoint.is_none())
            {
                rep.error(
                    input.span(),
                    format!("{key}.inputs.{iname}"),
                    format!(
                        "{} runs on host {ph:?}, which has no `endpoint` in [hosts.{ph}] for this host to connect to",
                        from
                    ),
                );
            }
        }
    }
}

fn check_output(
    rep: &mut Reporter,
    key: &str,
    name: &str,
    out: &OutputSpec,
    span: Option<std::ops::Range<usize>>,
) {
    if !valid_ident(name) {
        rep.error(
            span.clone(),
            key,
            format!("invalid output name {name:?}: {IDENT_RULE}"),
        );
    }
    if out.shape.len() > MAX_RANK {
        rep.error(
            span.clone(),
            format!("{key}.shape"),
            format!("rank {} exceeds the maximum of {MAX_RANK}", out.shape.len()),
        );
    }
    for d in &out.shape {
        match d {
            Dim::Fixed(0) => rep.error(
                span.clone(),
                format!("{key}.shape"),
                "dimensions must be ≥ 1",
            ),
            Dim::Symbol(s) if !valid_ident(s) => rep.error(
                span.clone(),
                format!("{key}.shape"),
                format!("invalid symbolic dimension {s:?}: {IDENT_RULE}"),
            ),
            _ => {}
        }
    }
    match (out.fixed_bytes(), out.max_bytes) {
        (Err(e), _) => rep.error(span.clone(), format!("{key}.shape"), e.to_string()),
        (Ok(Some(fixed)), Some(max)) if max < fixed => rep.error(
            span.clone(),
            format!("{key}.max_bytes"),
            format!("max_bytes ({max}) is smaller than the fixed shape needs ({fixed})"),
        ),
        _ => {}
    }
    if let Some(max) = out.max_bytes
        && max > MAX_PAYLOAD_BYTES
    {
        rep.error(
            span,
            format!("{key}.max_bytes"),
            format!("max_bytes ({max}) is more than the {MAX_PAYLOAD_BYTES} a sample may hold"),
        );
    }
}

/// Queue bounds and age bound of an input, or of a profile that sets them.
fn check_delivery(
    rep: &mut Reporter,
    span: Option<std::ops::Range<usize>>,
    key: &str,
    queue: usize,
    max_age_ms: Option<u64>,
) {
    if !(1..=MAX_QUEUE).contains(&queue) {
        rep.error(
            span.clone(),
            format!("{key}.queue"),
            format!("queue must be between 1 and {MAX_QUEUE}, got {queue}"),
        );
    }
    if max_age_ms == Some(0) {
        rep.error(
            span,
            format!("{key}.max_age_ms"),
            "max_age_ms must be at least 1: 0 would drop every frame",
        );
    }
}

/// Profiles set valid input keys and name nodes the graph has.
fn check_profiles(graph: &Graph, rep: &mut Reporter) {
    for (name, profile) in &graph.spec.profile {
        let key = format!("profile.{name}");
        let p = profile;
        check_delivery(
            rep,
            profile.span(),
            &key,
            p.queue.unwrap_or(1),
            p.max_age_ms,
        );
        for (id, node) in &p.node {
            let nkey = format!("{key}.node.{id}");
            if graph.node(id).is_none() {
                rep.error(node.span(), &nkey, format!("the graph has no node {id:?}"));
            }
            let o = node;
            check_delivery(rep, node.span(), &nkey, o.queue.unwrap_or(1), o.max_age_ms);
        }
    }
}

fn check_inputs(graph: &Graph, rep: &mut Reporter, n: &NodeSpec, key: &str) {
    // Symbol bindings are shared by all inputs of one node: ["H","W"] must agree across them.
    let mut bindings = HashMap::new();
    for (iname, input) in &n.inputs {
        let ikey = format!("{key}.inputs.{iname}");
        let span = input.span();
        let spec = &input.0;
        if !valid_ident(iname) {
            rep.error(
                span.clone(),
                &ikey,
                format!("invalid input name {iname:?}: {IDENT_RULE}"),
            );
        }
        check_delivery(rep, span.clone(), &ikey, spec.queue, spec.max_age_ms);
        let Some(from) = &spec.from else {
            if spec.required {
                rep.error(
                    span.clone(),
                    &ikey,
                    "required input is not connected: set `from = \"node/output\"` or `required = false`",
                );
            }
            continue;
        };
        let Some((src, port)) = split_port(from) else {
            rep.error(
                span.clone(),
                &ikey,
                format!("{:?} is not of the form \"node/output\"", from),
            );
            continue;
        };
        let Some(producer) = graph.node(src) else {
            let known: Vec<&str> = graph.nodes().map(|n| n.id.as_str()).collect();
            rep.error(
                span.clone(),
                &ikey,
                format!("unknown node {src:?} (nodes: {})", known.join(", ")),
            );
            continue;
        };
        let Some(out) = producer.outputs.get(port) else {
            let known: Vec<&str> = producer.outputs.keys().map(String::as_str).collect();
            rep.error(
                span.clone(),
                &ikey,
                format!(
                    "node {src:?} has no output {port:?} (outputs: {})",
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ),
            );
            continue;
        };
        if let Err(msg) = port_accepts(
            spec.dtype.as_ref(),
            spec.shape.as_deref(),
            out,
            &mut bindings,
        ) {
            rep.error(span.clone(), &ikey, format!("{msg} (from {:?})", from));
        }
    }
}

/// Whether an input that expects `dtype`/`shape` can take what `out` produces.
pub fn port_accepts(
    dtype: Option<&DTypeSet>,
    shape: Option<&[Dim]>,
    out: &OutputSpec,
    bindings: &mut HashMap<String, Dim>,
) -> Result<(), String> {
    if let Some(want) = dtype
        && !want.contains(out.dtype)
    {
        return Err(format!(
            "dtype mismatch: expects {want}, producer outputs {}",
            out.dtype
        ));
    }
    if let Some(want) = shape {
        // Symbols bind on first use; a producer's symbol may fit a fixed extent, and the
        // frames are checked again at run time.
        fit(want, &out.shape, Some(bindings), Symbolic::MayFit).map_err(|why| {
            format!(
                "shape mismatch: expects {}, producer outputs {} ({why})",
                shape_to_string(want),
                shape_to_string(&out.shape)
            )
        })?;
    }
    Ok(())
}

fn check_cycles(graph: &Graph, rep: &mut Reporter) {
    use petgraph::graphmap::DiGraphMap;
    let mut g: DiGraphMap<&str, ()> = DiGraphMap::new();
    for n in graph.nodes() {
        g.add_node(&n.id);
        for input in n.inputs.values() {
            if let Some(from) = &input.0.from
                && let Some((src, _)) = split_port(from)
                && graph.node(src).is_some()
            {
                g.add_edge(src, &n.id, ());
            }
        }
    }
    if petgraph::algo::toposort(&g, None).is_err() {
        for mut scc in petgraph::algo::tarjan_scc(&g) {
            if scc.len() == 1 && !g.contains_edge(scc[0], scc[0]) {
                continue;
            }
            // Report at the cycle's first node in the file, members in file order.
            scc.sort_by_key(|id| graph.position(id));
            let first = graph.node(scc[0]).expect("known node");
            rep.error(
                first.id.span(),
                format!("node.{}.inputs", scc[0]),
                format!(
                    "the graph has a cycle through {} → {}",
                    scc.join(" → "),
                    scc[0]
                ),
            );
        }
    }
}
