//! Graph validation, in two passes:
//! - [`check_structure`] needs only the file: ids, connections, cycles, port dtype/shape.
//! - [`check_environment`] also resolves executables and asks each for its [`Contract`],
//!   then checks params (kinds, ranges), required inputs, files and port types against it,
//!   and lets validating nodes check their model files ([`super::validation`]).

use super::diag::Reporter;
use super::exec::query_contract;
pub use super::exec::resolve_exec;
use super::spec::{DTypeSet, Dim, NodeSpec, OutputSpec, shape_to_string};
use super::{Diagnostics, Graph, split_port};
use crate::contract::{Contract, ParamKind};
use crate::shape::{Symbolic, fit};
use crate::tensor::{DType, MAX_PAYLOAD_BYTES, MAX_RANK};
use std::collections::HashMap;
use std::path::PathBuf;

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

pub fn check_structure(graph: &Graph) -> Diagnostics {
    let mut rep = graph.reporter();
    let meta = &graph.spec.graph;
    let name = &meta.get_ref().name;
    if !valid_ident(name.get_ref()) {
        rep.error(
            name.span(),
            "graph.name",
            format!("invalid graph name {:?}: {IDENT_RULE}", name.get_ref()),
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
    let mut first_seen: HashMap<&str, usize> = HashMap::new();
    for node in &graph.spec.node {
        let n = node.get_ref();
        let id = n.id.get_ref().as_str();
        let key = format!("node.{id}");
        if !valid_ident(id) {
            rep.error(
                n.id.span(),
                format!("{key}.id"),
                format!("invalid node id {id:?}: {IDENT_RULE}"),
            );
        }
        if let Some(&first) = first_seen.get(id) {
            let (line, _) = super::diag::line_col(&graph.source, first);
            rep.error(
                n.id.span(),
                format!("{key}.id"),
                format!("duplicate node id {id:?} (first defined on line {line})"),
            );
        } else {
            first_seen.insert(id, n.id.span().start);
        }
        if n.exec.get_ref().trim().is_empty() {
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
                out.get_ref(),
                out.span(),
            );
        }
        check_inputs(graph, &mut rep, n, &key);
        if let Some(r) = &n.restart {
            let spec = r.get_ref();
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
            && !(1..=60_000).contains(&a.get_ref().timeout_ms)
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
    if let Some(d) = &graph.spec.graph.get_ref().default_host
        && !hosts.contains_key(d.get_ref())
    {
        rep.error(
            d.span(),
            "graph.default_host",
            format!("no host {:?} in [hosts] ({})", d.get_ref(), declared()),
        );
    }
    for n in graph.nodes() {
        let key = format!("node.{}", n.id.get_ref());
        if let Some(h) = &n.host
            && !hosts.contains_key(h.get_ref())
        {
            let why = if hosts.is_empty() {
                "the graph declares no [hosts]".to_string()
            } else {
                format!("[hosts] declares {}", declared())
            };
            rep.error(
                h.span(),
                format!("{key}.host"),
                format!("unknown host {:?}: {why}", h.get_ref()),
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
            let Some(from) = &input.get_ref().0.from else {
                continue;
            };
            let Some(producer) = split_port(from.get_ref()).and_then(|(p, _)| graph.node(p)) else {
                continue;
            };
            let (ph, ch) = (graph.host_of(producer), graph.host_of(n));
            if let Some(ph) = ph
                && ph != ch.unwrap_or_default()
                && hosts
                    .get(ph)
                    .is_some_and(|h| h.get_ref().endpoint.is_none())
            {
                rep.error(
                    input.span(),
                    format!("{key}.inputs.{iname}"),
                    format!(
                        "{} runs on host {ph:?}, which has no `endpoint` in [hosts.{ph}] for this host to connect to",
                        from.get_ref()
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
    span: std::ops::Range<usize>,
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
    span: std::ops::Range<usize>,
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
        let p = profile.get_ref();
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
            let o = node.get_ref();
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
        let spec = &input.get_ref().0;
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
        let Some((src, port)) = split_port(from.get_ref()) else {
            rep.error(
                span.clone(),
                &ikey,
                format!("{:?} is not of the form \"node/output\"", from.get_ref()),
            );
            continue;
        };
        let Some(producer) = graph.node(src) else {
            let known: Vec<&str> = graph.nodes().map(|n| n.id.get_ref().as_str()).collect();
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
            out.get_ref(),
            &mut bindings,
        ) {
            rep.error(
                span.clone(),
                &ikey,
                format!("{msg} (from {:?})", from.get_ref()),
            );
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
        g.add_node(n.id.get_ref());
        for input in n.inputs.values() {
            if let Some(from) = &input.get_ref().0.from
                && let Some((src, _)) = split_port(from.get_ref())
                && graph.node(src).is_some()
            {
                g.add_edge(src, n.id.get_ref(), ());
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

/// Resolve every executable and check every node against its contract, then let the
/// nodes that validate their files (models, …) check them, and compare how tensors packed
/// on an edge are laid out at both ends.
pub fn check_environment(graph: &Graph) -> Diagnostics {
    let mut rep = graph.reporter();
    // One lookup and one `--contract` per distinct executable, not per node: a large graph
    // repeats a few kinds of node many times.
    let mut resolved: HashMap<&str, Result<PathBuf, String>> = HashMap::new();
    let mut asked: HashMap<PathBuf, Result<Contract, String>> = HashMap::new();
    let mut validating = vec![];
    for n in graph.nodes() {
        let id = n.id.get_ref();
        let exe = resolved
            .entry(n.exec.get_ref())
            .or_insert_with(|| resolve_exec(graph, n.exec.get_ref()));
        let exe = match exe {
            Err(msg) => {
                rep.error(n.exec.span(), format!("node.{id}.exec"), msg.clone());
                continue;
            }
            Ok(_) if !n.contract => continue,
            Ok(exe) => exe,
        };
        let contract = asked
            .entry(exe.clone())
            .or_insert_with(|| query_contract(exe));
        match contract {
            Ok(c) => {
                let before = rep.out.0.len();
                check_contract(graph, n, c, &mut rep);
                // A node whose entry is already wrong would only repeat it.
                if c.validates && rep.out.0.len() == before {
                    validating.push((n, exe.clone()));
                }
            }
            Err(msg) => rep.error(n.exec.span(), format!("node.{id}.exec"), msg.clone()),
        }
    }
    super::validation::check_validations(graph, &validating, &mut rep);
    rep.out
}

/// Check one node of the graph against its contract.
pub fn check_contract(graph: &Graph, n: &NodeSpec, c: &Contract, rep: &mut Reporter) {
    let id = n.id.get_ref();
    let key = format!("node.{id}");
    let kind = &c.kind;
    for (pname, v) in &n.params {
        let pkey = format!("{key}.params.{pname}");
        let Some(p) = c.find_param(pname) else {
            let known: Vec<&str> = c.params.iter().map(|p| p.name.as_str()).collect();
            rep.error(
                v.span(),
                pkey,
                format!(
                    "unknown param for node kind {kind:?} (it takes: {})",
                    known.join(", ")
                ),
            );
            continue;
        };
        if let Err(why) = p.validate(v.get_ref()) {
            rep.error(v.span(), &pkey, why);
        } else if p.kind == ParamKind::Path
            && let Some(file) = v.get_ref().as_str()
            && !graph.dir().join(file).exists()
        {
            rep.error(
                v.span(),
                &pkey,
                format!("file {} does not exist", graph.dir().join(file).display()),
            );
        }
    }
    for p in c.params.iter().filter(|p| p.required) {
        if !n.params.contains_key(&p.name) {
            rep.error(
                n.id.span(),
                format!("{key}.params.{}", p.name),
                format!("required param missing for node kind {kind:?}: {}", p.help),
            );
        }
    }

    for (iname, input) in &n.inputs {
        if !c.any_inputs && !c.inputs.iter().any(|p| &p.name == iname) {
            let known: Vec<&str> = c.inputs.iter().map(|p| p.name.as_str()).collect();
            rep.error(
                input.span(),
                format!("{key}.inputs.{iname}"),
                format!(
                    "node kind {kind:?} has no input {iname:?} (inputs: {})",
                    known.join(", ")
                ),
            );
        }
    }
    let mut bindings = HashMap::new();
    for p in &c.inputs {
        let ikey = format!("{key}.inputs.{}", p.name);
        let connected = n.inputs.get(&p.name).and_then(|i| {
            let from = i.get_ref().0.from.as_ref()?;
            let (src, port) = split_port(from.get_ref())?;
            Some((i.span(), graph.output(src, port)?))
        });
        match connected {
            None if p.required && !n.inputs.contains_key(&p.name) => rep.error(
                n.id.span(),
                ikey,
                format!("required input of node kind {kind:?} is not connected"),
            ),
            Some((span, out)) => {
                if let Err(msg) =
                    port_accepts(p.dtype.as_ref(), p.shape.as_deref(), out, &mut bindings)
                {
                    rep.error(
                        span,
                        ikey,
                        format!("{msg} (contract of node kind {kind:?})"),
                    );
                }
            }
            None => {}
        }
    }

    for (oname, out) in &n.outputs {
        let okey = format!("{key}.outputs.{oname}");
        let Some(p) = c.outputs.iter().find(|p| &p.name == oname) else {
            if c.any_outputs {
                continue;
            }
            let known: Vec<&str> = c.outputs.iter().map(|p| p.name.as_str()).collect();
            rep.error(
                out.span(),
                okey,
                format!(
                    "node kind {kind:?} has no output {oname:?} (outputs: {})",
                    known.join(", ")
                ),
            );
            continue;
        };
        if let Err(msg) = output_matches_contract(graph, n, p, out.get_ref()) {
            rep.error(
                out.span(),
                okey,
                format!("{msg} (contract of node kind {kind:?})"),
            );
        }
    }
    for p in &c.outputs {
        if p.required && !n.outputs.contains_key(&p.name) {
            rep.error(
                n.id.span(),
                format!("{key}.outputs.{}", p.name),
                "output not declared: add its dtype and shape so consumers can be checked",
            );
        }
    }
}

fn output_matches_contract(
    graph: &Graph,
    n: &NodeSpec,
    p: &crate::contract::PortContract,
    out: &OutputSpec,
) -> Result<(), String> {
    let param =
        |name: &str| -> Option<toml::Value> { n.params.get(name).map(|v| v.get_ref().clone()) };
    let mut bindings = HashMap::new();
    port_accepts(p.dtype.as_ref(), p.shape.as_deref(), out, &mut bindings)?;
    if let Some(dp) = &p.dtype_param
        && let Some(v) = param(dp)
    {
        let d = v.as_str().and_then(DType::from_name);
        if d != Some(out.dtype) {
            return Err(format!(
                "declared dtype {} but param {dp:?} = {v}",
                out.dtype
            ));
        }
    }
    if let Some(sp) = &p.shape_param
        && let Some(v) = param(sp)
    {
        let dims: Option<Vec<Dim>> = v.as_array().map(|a| {
            a.iter()
                .filter_map(|x| {
                    x.as_integer()
                        .and_then(|i| u64::try_from(i).ok())
                        .map(Dim::Fixed)
                })
                .collect()
        });
        if dims.as_deref() != Some(out.shape.as_slice()) {
            return Err(format!(
                "declared shape {} but param {sp:?} = {v}",
                shape_to_string(&out.shape)
            ));
        }
    }
    if let Some(input) = &p.same_as
        && let Some(i) = n.inputs.get(input)
        && let Some(from) = &i.get_ref().0.from
        && let Some((src, port)) = split_port(from.get_ref())
        && let Some(up) = graph.output(src, port)
        && (up.dtype != out.dtype || up.shape != out.shape)
    {
        return Err(format!(
            "declared {}{} but it must equal input {input:?}: {}{}",
            out.dtype,
            shape_to_string(&out.shape),
            up.dtype,
            shape_to_string(&up.shape)
        ));
    }
    Ok(())
}
