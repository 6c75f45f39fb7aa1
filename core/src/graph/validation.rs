//! The last pass of `gradeflow check`: nodes whose contract says they validate are asked
//! `--validate` (they read their model files against their contract, as they do at start),
//! and tensors packed on an edge are compared between the producer and the consumer.

use super::diag::Reporter;
use super::exec::{self, Program};
use super::{Graph, NodeSpec, split_port};
use crate::contract::{Part, Refusal, Validation, compare_parts};
use std::collections::HashMap;
use std::ops::Range;

/// Ask every `(node, program)` for its verdict, a few at a time, and report refusals
/// at the key they name; then compare packed tensors across each edge.
pub fn check_validations(graph: &Graph, nodes: &[(&NodeSpec, Program)], rep: &mut Reporter) {
    let parallel = std::thread::available_parallelism().map_or(2, |n| n.get());
    let mut answers: Vec<(&NodeSpec, Validation)> = vec![];
    for chunk in nodes.chunks(parallel) {
        let results: Vec<Result<Validation, String>> = std::thread::scope(|s| {
            let running: Vec<_> = chunk
                .iter()
                .map(|(n, exe)| s.spawn(move || exec::validate(exe, &graph.path, &n.id)))
                .collect();
            running
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err("the check panicked".into()))
                })
                .collect()
        });
        for (&(n, _), result) in chunk.iter().zip(results) {
            match result {
                Ok(v) => {
                    if let Some(r) = &v.refusal {
                        report(rep, n, r);
                    }
                    answers.push((n, v));
                }
                Err(msg) => rep.error(n.exec.span(), format!("node.{}.exec", n.id), msg),
            }
        }
    }
    compare_packing(&answers, rep);
}

/// A refusal at the line of the key it names in the node's entry.
fn report(rep: &mut Reporter, n: &NodeSpec, r: &Refusal) {
    let id = &n.id;
    let (key, span) = match r.key.as_deref() {
        Some(k) => (format!("node.{id}.{k}"), span_of(n, k)),
        None => (format!("node.{id}"), n.id.span()),
    };
    rep.error(span, key, r.message.clone());
}

/// Where `params.x`, `inputs.x` or `outputs.x` is written, else the node's id.
fn span_of(n: &NodeSpec, key: &str) -> Option<Range<usize>> {
    let found = match key.split_once('.') {
        Some(("params", k)) => n.params.get(k).and_then(|v| v.span()),
        Some(("inputs", k)) => n.inputs.get(k).and_then(|v| v.span()),
        Some(("outputs", k)) => n.outputs.get(k).and_then(|v| v.span()),
        _ => None,
    };
    found.or_else(|| n.id.span())
}

/// Every input a node unpacks must be packed the same way by its producer.
fn compare_packing(answers: &[(&NodeSpec, Validation)], rep: &mut Reporter) {
    let packed: HashMap<(&str, &str), &[Part]> = answers
        .iter()
        .flat_map(|(n, v)| {
            v.outputs
                .iter()
                .map(|(o, parts)| ((n.id.as_str(), o.as_str()), parts.as_slice()))
        })
        .collect();
    for (n, v) in answers {
        for (input, want) in &v.inputs {
            let Some(i) = n.inputs.get(input) else {
                continue;
            };
            let Some(from) = &i.0.from else {
                continue;
            };
            let Some(got) = split_port(from).and_then(|p| packed.get(&p)) else {
                continue;
            };
            if let Err(msg) = compare_parts(got, want) {
                rep.error(
                    i.span(),
                    format!("node.{}.inputs.{input}", n.id),
                    format!("{}: {msg}", from),
                );
            }
        }
    }
}
