//! One node's graph entry against its contract: params (names, kinds, ranges, files),
//! required inputs, and declared ports against what the node says it accepts and produces.

use super::port_accepts;
use crate::contract::{Contract, ParamKind};
use crate::graph::diag::Reporter;
use crate::graph::spec::{Dim, NodeSpec, OutputSpec, shape_to_string};
use crate::graph::{Graph, split_port};
use crate::tensor::DType;
use std::collections::HashMap;

/// Check one node of the graph against its contract.
pub fn check_contract(graph: &Graph, n: &NodeSpec, c: &Contract, rep: &mut Reporter) {
    let id = &n.id;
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
        if let Err(why) = p.validate(v) {
            rep.error(v.span(), &pkey, why);
        } else if p.kind == ParamKind::Path
            && let Some(file) = v.as_str()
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
            let from = i.0.from.as_ref()?;
            let (src, port) = split_port(from)?;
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
        if let Err(msg) = output_matches_contract(graph, n, p, out) {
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
        |name: &str| -> Option<toml::Value> { n.params.get(name).map(|v| toml::Value::clone(v)) };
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
        && let Some(from) = &i.0.from
        && let Some((src, port)) = split_port(from)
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
