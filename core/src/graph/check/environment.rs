//! The rules that need the executables: each node's contract, asked with `--contract`, and
//! the validation hooks of nodes that check their files, asked with `--validate`.

use super::check_contract;
use crate::contract::Contract;
use crate::graph::exec::{Program, query_contract, resolve_program};
use crate::graph::{Diagnostics, Graph};
use std::collections::HashMap;

/// Resolve every executable and check every node against its contract, then let the
/// nodes that validate their files (models, …) check them, and compare how tensors packed
/// on an edge are laid out at both ends.
pub fn check_environment(graph: &Graph) -> Diagnostics {
    let mut rep = graph.reporter();
    // One lookup and one `--contract` per distinct executable, not per node: a large graph
    // repeats a few kinds of node many times.
    let mut resolved: HashMap<(&str, Option<&str>), Result<Program, String>> = HashMap::new();
    let mut asked: HashMap<Program, Result<Contract, String>> = HashMap::new();
    let mut validating = vec![];
    for n in graph.nodes() {
        let id = &n.id;
        let exe = resolved
            .entry((&n.exec, n.python.as_deref().map(String::as_str)))
            .or_insert_with(|| resolve_program(graph, n));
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
    crate::graph::validation::check_validations(graph, &validating, &mut rep);
    rep.out
}
