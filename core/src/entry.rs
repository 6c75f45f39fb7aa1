//! A node's graph entry read without starting the node: its params (graph value, else the
//! contract's default), the ports the graph declares around it, and the validation hook of
//! nodes that check files their params name.
//!
//! A validating node answers `--validate --graph G --node ID` by running its hook on its
//! entry and printing a [`Validation`] as JSON; `gradeflow check` asks it after the static
//! checks, so a bad model is refused with the file, line and key of its param before
//! anything starts. At start the node runs the same hook, and hands its result to the body.

use crate::contract::{Contract, Part, Refusal, Validation, compare_parts};
use crate::error::{Error, Result};
use crate::graph::{Graph, NodeSpec, OutputSpec, exec, split_port};
use crate::node::{NodeContext, run_node};
use crate::shape::{Symbolic, fit};
use serde::de::DeserializeOwned;
use std::cell::RefCell;
use std::process::ExitCode;

/// One node of a graph with its contract; what a validation hook reads.
pub struct NodeEntry<'g> {
    graph: &'g Graph,
    spec: &'g NodeSpec,
    contract: &'g Contract,
    packing: RefCell<Validation>,
}

impl<'g> NodeEntry<'g> {
    /// The entry `spec` of `graph`, read against the node's `contract` (whose defaults fill
    /// params the graph leaves unset).
    pub fn new(graph: &'g Graph, spec: &'g NodeSpec, contract: &'g Contract) -> Self {
        NodeEntry {
            graph,
            spec,
            contract,
            packing: RefCell::default(),
        }
    }

    /// The whole graph the entry belongs to, for a hook that needs more than its own entry.
    pub fn graph(&self) -> &'g Graph {
        self.graph
    }

    /// The node's entry as the graph file gives it (params, inputs, outputs).
    pub fn spec(&self) -> &'g NodeSpec {
        self.spec
    }

    /// A param from the graph, else the contract's default. Its kind and range were
    /// checked against the contract before the node got here.
    pub fn param<T: DeserializeOwned>(&self, name: &str) -> Result<T> {
        let err = |message: String| Error::Param {
            name: name.into(),
            message,
        };
        if let Some(v) = self.spec.params.get(name) {
            return toml::Value::clone(v)
                .try_into()
                .map_err(|e: toml::de::Error| err(e.message().to_string()));
        }
        match self
            .contract
            .find_param(name)
            .and_then(|p| p.default.clone())
        {
            Some(v) => serde_json::from_value(v).map_err(|e| err(e.to_string())),
            None => Err(err("not set in the graph and without a default".into())),
        }
    }

    /// The declared output that input `name` is connected to (`None` when unconnected).
    pub fn upstream(&self, name: &str) -> Option<&'g OutputSpec> {
        let input = self.spec.inputs.get(name)?;
        let from = input.0.from.as_ref()?;
        let (node, output) = split_port(from)?;
        self.graph.output(node, output)
    }

    /// Refuse unless input `name`'s producer declares exactly `want` (when connected): a
    /// model node calls this with its model's shape.
    pub fn expect_input_shape(&self, name: &str, want: &[usize]) -> Result<(), Refusal> {
        match self.upstream(name) {
            Some(spec) => expect_shape(spec, want).map_err(|m| Refusal::input(name, m)),
            None => Ok(()),
        }
    }

    /// Refuse unless this node's output `name` is declared exactly `want`.
    pub fn expect_output_shape(&self, name: &str, want: &[usize]) -> Result<(), Refusal> {
        let spec = self
            .spec
            .outputs
            .get(name)
            .ok_or_else(|| Refusal::output(name, "not declared in the graph"))?;
        expect_shape(spec, want).map_err(|m| Refusal::output(name, m))
    }

    /// Declare that input `name` is several tensors packed into one, which the node splits
    /// as `parts`; the producer must pack the same names and shapes in the same order.
    pub fn unpacks_input(&self, name: &str, parts: Vec<Part>) {
        self.packing.borrow_mut().inputs.insert(name.into(), parts);
    }

    /// Declare that output `name` packs `parts`, in this order, into one flat tensor.
    pub fn packs_output(&self, name: &str, parts: Vec<Part>) {
        self.packing.borrow_mut().outputs.insert(name.into(), parts);
    }

    /// Refuse unless every input this node unpacks is packed the same way by its producer,
    /// which is asked with `--validate` (a node on another host, or one without a
    /// contract, is not asked here).
    fn check_upstream_packing(&self) -> Result<(), Refusal> {
        let inputs = self.packing.borrow().inputs.clone();
        for (input, want) in &inputs {
            let Some((node, output)) = self.spec.inputs.get(input).and_then(|i| {
                let from = i.0.from.as_ref()?;
                split_port(from)
            }) else {
                continue;
            };
            let Some(producer) = self.graph.node(node).filter(|p| !p.remote && p.contract) else {
                continue;
            };
            let ask = || -> Result<Option<Validation>, String> {
                let exe = exec::resolve_program(self.graph, producer)?;
                // Only a node that validates understands `--validate`; any other would
                // take the flag for a node argument and start.
                if !exec::query_contract(&exe)?.validates {
                    return Ok(None);
                }
                exec::validate(&exe, &self.graph.path, node).map(Some)
            };
            let Some(answer) = ask().map_err(|m| Refusal::input(input, m))? else {
                continue;
            };
            if let Some(got) = answer.outputs.get(output) {
                compare_parts(got, want)
                    .map_err(|m| Refusal::input(input, format!("{node}/{output}: {m}")))?;
            }
        }
        Ok(())
    }
}

/// Refuse a declared port unless it promises exactly the model's shape `want`.
fn expect_shape(spec: &OutputSpec, want: &[usize]) -> Result<(), String> {
    fit(want, &spec.shape, None, Symbolic::Refused).map_err(|_| {
        format!(
            "declared {} in the graph; the model takes {want:?}",
            crate::graph::spec::shape_to_string(&spec.shape)
        )
    })
}

/// A refusal at start stops the node as a configuration error of the key it names.
impl From<Refusal> for Error {
    fn from(r: Refusal) -> Error {
        match r.key.as_deref().and_then(|k| k.strip_prefix("params.")) {
            Some(name) => Error::Param {
                name: name.into(),
                message: r.message,
            },
            None => Error::Contract(r.to_string()),
        }
    }
}

/// A hook's error is pinned to its param when it names one.
impl From<Error> for Refusal {
    fn from(e: Error) -> Refusal {
        match e {
            Error::Param { name, message } => Refusal::param(&name, message),
            e => Refusal {
                key: None,
                message: e.report().to_string(),
            },
        }
    }
}

/// [`run_node`] for a node that checks files its params name (models, …) against its
/// contract. `validate` answers `--validate` without starting the graph, and runs again
/// at start, where its result goes to `body`: one implementation for both.
pub fn run_node_validated<V>(
    mut contract: Contract,
    validate: impl Fn(&NodeEntry) -> Result<V, Refusal>,
    body: impl FnOnce(&mut NodeContext, V) -> Result<()>,
) -> ExitCode {
    contract.validates = true;
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--validate") {
        return answer_validate(&contract, &args, &validate);
    }
    run_node(contract, |ctx| {
        let value = validated(ctx, &validate)?;
        body(ctx, value)
    })
}

/// What a validated node checks at start, before its body: `validate` on its entry, then
/// its upstream's packing. The test harness starts nodes through it too
/// ([`NodeTest::run_validated`](crate::testing::NodeTest::run_validated)).
pub(crate) fn validated<V>(
    ctx: &NodeContext,
    validate: impl Fn(&NodeEntry) -> Result<V, Refusal>,
) -> crate::Result<V> {
    let entry = ctx.entry();
    let value = validate(&entry)?;
    entry.check_upstream_packing()?;
    Ok(value)
}

/// Print the [`Validation`] of `--graph G --node ID`; exit 0 when the node accepts it.
fn answer_validate<V>(
    contract: &Contract,
    args: &[String],
    validate: &impl Fn(&NodeEntry) -> Result<V, Refusal>,
) -> ExitCode {
    let value_of = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
    };
    let answer = match (value_of("--graph"), value_of("--node")) {
        (Some(graph), Some(node)) => validation_of(contract, graph, node, validate),
        _ => Validation {
            refusal: Some(Refusal {
                key: None,
                message: "--validate needs --graph FILE --node ID".into(),
            }),
            ..Validation::default()
        },
    };
    match serde_json::to_string(&answer) {
        Ok(json) if crate::node::print_answer(&json) => {}
        Ok(_) => return ExitCode::FAILURE,
        Err(e) => {
            eprintln!("cannot serialise the validation: {e}");
            return ExitCode::FAILURE;
        }
    }
    if answer.refusal.is_some() {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn validation_of<V>(
    contract: &Contract,
    graph: &str,
    node: &str,
    validate: &impl Fn(&NodeEntry) -> Result<V, Refusal>,
) -> Validation {
    let refused = |message: String| Validation {
        refusal: Some(Refusal { key: None, message }),
        ..Validation::default()
    };
    let graph = match Graph::load(graph) {
        Ok(g) => g,
        Err(e) => return refused(e.to_string()),
    };
    let Some(spec) = graph.node(node) else {
        return refused(format!("graph {:?} has no node {node:?}", graph.name()));
    };
    let entry = NodeEntry::new(&graph, spec, contract);
    let refusal = validate(&entry).err();
    Validation {
        refusal,
        ..entry.packing.into_inner()
    }
}
