//! Params declared once: a node's param struct is its contract's params and what it reads.
//!
//! ```
//! use gradeflow_core::prelude::*;
//! use std::path::PathBuf;
//!
//! #[derive(Params)]
//! struct ScaleParams {
//!     /// multiplies every element
//!     #[param(default = 2.0, above = 0.0)]
//!     factor: f64,
//!     /// frames per second
//!     #[param(default = 10.0, min = 0.0)]
//!     rate_hz: f64,
//!     /// a lookup table (relative to the graph file); empty = none
//!     #[param(path)]
//!     table: Option<PathBuf>,
//! }
//!
//! let contract = Contract::new("scale", "multiplies a tensor").params::<ScaleParams>();
//! assert_eq!(contract.params[0].name, "factor");
//! // In the node: `let p: ScaleParams = ctx.params()?;`
//! ```
//!
//! Each field is one param, named after the field (`r#loop` is `loop`; `name = "..."`
//! renames). Its kind follows the field's type ([`ParamType`]); its help is the doc comment
//! (or `help = "..."`). `#[param(...)]` takes:
//!
//! - `default = EXPR`, of the type [`ParamType::Default`] names (`&str` for a `String`), or
//!   a bare `default` for the type's `Default` (an empty string, list or map). A field
//!   without one is required, unless it is an `Option`, which is `None` when unset.
//! - `min`, `max` (inclusive), `above`, `below` (exclusive): the numeric range, also of every
//!   element of an array; `allow_non_finite` accepts NaN and ±inf.
//! - `one_of = ["sim", "replay"]`: the strings a `String` (or `Option<String>`) accepts.
//! - `path`: a `PathBuf` that must exist, resolved against the graph file's directory;
//!   an `Option<PathBuf>` defaults to empty, which reads as `None`.
//! - `path, need_not_exist`: the same for a file that need not exist when the graph is
//!   checked (one the node writes, a FIFO made later); its contract kind is `string`.
//! - `flatten`, alone: the field is another param struct, whose params are this struct's
//!   too (a set several nodes share, such as `gradeflow_onnx::BackendParams`).
//!
//! The node's graph entry was checked against the contract (kinds, ranges, files) before
//! the struct is read, so reading fails only where a value does not fit the field's type
//! (an integer beyond `u16`), with the param's name.

use crate::contract::{Contract, ParamContract, ParamKind};
use crate::entry::NodeEntry;
use crate::error::Result;
use crate::node::NodeContext;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use gradeflow_derive::Params;

/// A node's params: what `#[derive(Params)]` writes for a param struct.
pub trait Params: Sized {
    /// The contract's params, one per field, in field order.
    fn contracts() -> Vec<ParamContract>;
    /// Every field from the node's graph entry (or its default).
    fn read(entry: &NodeEntry<'_>) -> Result<Self>;
}

/// A Rust type a param can have, and the kind its contract declares.
pub trait ParamType: DeserializeOwned {
    /// The kind the contract declares, which `gradeflow check` checks the graph's value for.
    const KIND: ParamKind;
    /// Whether the param may be left unset without a default.
    const OPTIONAL: bool = false;
    /// What `#[param(default = ...)]` is written as.
    type Default: Serialize;
}

macro_rules! param_types {
    ($kind:ident: $($t:ty),*) => {
        $(impl ParamType for $t {
            const KIND: ParamKind = ParamKind::$kind;
            type Default = $t;
        })*
    };
}

param_types!(Int: i8, i16, i32, i64, u8, u16, u32, u64, usize, isize);
param_types!(Float: f64);
param_types!(Bool: bool);
param_types!(Table: toml::Table);

/// Written as an `f64`, so that the contract states the default as the graph would write it
/// (`11.18`, not `11.180000305175781`).
impl ParamType for f32 {
    const KIND: ParamKind = ParamKind::Float;
    type Default = f64;
}

impl ParamType for String {
    const KIND: ParamKind = ParamKind::String;
    type Default = &'static str;
}

/// Written as a list of the elements' defaults (`vec!["tcp/…"]` for a `Vec<String>`).
impl<T: ParamType> ParamType for Vec<T> {
    const KIND: ParamKind = ParamKind::Array;
    type Default = Vec<T::Default>;
}

impl<T: ParamType, const N: usize> ParamType for [T; N]
where
    [T; N]: DeserializeOwned,
    [T::Default; N]: Serialize,
{
    const KIND: ParamKind = ParamKind::Array;
    type Default = [T::Default; N];
}

impl<V: DeserializeOwned + Serialize> ParamType for BTreeMap<String, V> {
    const KIND: ParamKind = ParamKind::Table;
    type Default = BTreeMap<String, V>;
}

impl<T: ParamType> ParamType for Option<T> {
    const KIND: ParamKind = T::KIND;
    const OPTIONAL: bool = true;
    type Default = Option<T::Default>;
}

/// A field `one_of` may restrict: a string, or an optional one.
pub trait StringParam {}
impl StringParam for String {}
impl StringParam for Option<String> {}

/// A field a path param resolves into.
pub trait PathParam: Sized {
    /// The default of a param declared without one: required, or empty for none.
    const UNSET: Option<&'static str>;
    /// The graph's text, resolved against the graph file's directory `dir`.
    fn resolve(dir: &Path, text: String) -> Self;
}

impl PathParam for PathBuf {
    const UNSET: Option<&'static str> = None;
    fn resolve(dir: &Path, text: String) -> Self {
        dir.join(text)
    }
}

impl PathParam for Option<PathBuf> {
    const UNSET: Option<&'static str> = Some("");
    fn resolve(dir: &Path, text: String) -> Self {
        (!text.is_empty()).then(|| dir.join(text))
    }
}

impl Contract {
    /// Declare the params of a param struct.
    pub fn params<P: Params>(mut self) -> Self {
        self.params.extend(P::contracts());
        self
    }
}

impl NodeEntry<'_> {
    /// Every param of this entry as the node's param struct.
    pub fn params<P: Params>(&self) -> Result<P> {
        P::read(self)
    }
}

impl NodeContext {
    /// Every param of this node as its param struct: `let p: FftParams = ctx.params()?;`.
    pub fn params<P: Params>(&self) -> Result<P> {
        P::read(&self.entry())
    }
}

/// What `#[derive(Params)]` expands to; not for hand-written code.
#[doc(hidden)]
pub mod derive {
    use super::*;

    /// The contract of a param read as `T`.
    pub fn value<T: ParamType>(name: &str, default: Option<T::Default>) -> ParamContract {
        let p = ParamContract::of(name, T::KIND);
        match default {
            Some(d) => p.default(d),
            // Unset reads as the JSON null, which is `None`.
            None if T::OPTIONAL => p.default(()),
            None => p.required(),
        }
    }

    /// The contract of a path param; `exists`: the file must be there before the node starts.
    pub fn path<T: PathParam>(name: &str, exists: bool, default: Option<&str>) -> ParamContract {
        let kind = if exists {
            ParamKind::Path
        } else {
            ParamKind::String
        };
        let p = ParamContract::of(name, kind);
        match default.or(T::UNSET) {
            Some(d) => p.default(d),
            None => p.required(),
        }
    }

    /// `p` restricted to `choices`; only a string field takes them.
    pub fn one_of<T: StringParam>(p: ParamContract, choices: &[&str]) -> ParamContract {
        p.one_of(choices)
    }

    pub fn read<T: ParamType>(entry: &NodeEntry<'_>, name: &str) -> Result<T> {
        entry.param(name)
    }

    pub fn read_path<T: PathParam>(entry: &NodeEntry<'_>, name: &str) -> Result<T> {
        Ok(T::resolve(entry.graph().dir(), entry.param(name)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Graph;
    use crate::prelude::{Error, Params};

    /// A struct with one param of each way of declaring one.
    #[derive(Params, Debug)]
    #[allow(dead_code)] // the fields are read through Debug and the contract
    struct Demo {
        /// frames per second
        #[param(default = 10.0, min = 0.0)]
        rate_hz: f64,
        #[param(default = "linear", one_of = ["linear", "sqrt"], help = "how the magnitude is scaled")]
        magnitude: String,
        /// a shape, e.g.
        /// [128, 256]
        #[param(min = 1)]
        shape: Vec<u64>,
        #[param(default = [2, 4])]
        train: [usize; 2],
        #[param(default)]
        views: BTreeMap<String, f64>,
        #[param(above = 0.0, below = 1.0)]
        seed: Option<f64>,
        #[param(default = false)]
        r#loop: bool,
        #[param(name = "port", default = 4098)]
        data_port: u16,
        #[param(path, default = "model.onnx")]
        model: PathBuf,
        #[param(path)]
        replay: Option<PathBuf>,
        #[param(path, need_not_exist)]
        report: PathBuf,
        #[param(default = 0.0, allow_non_finite)]
        bias: f64,
        #[param(default = 0.32)]
        beta: f32,
    }

    /// Params shared by several nodes, flattened into each.
    #[derive(Params, Debug)]
    struct Shared {
        /// how it runs
        #[param(default = "a", one_of = ["a", "b"])]
        how: String,
    }

    #[derive(Params, Debug)]
    struct WithShared {
        #[param(default = 1)]
        first: u32,
        #[param(flatten)]
        shared: Shared,
        #[param(default = 2)]
        last: u32,
    }

    #[test]
    fn a_flattened_struct_adds_its_params_in_place_and_reads_them() {
        let c = Contract::new("demo", "").params::<WithShared>();
        let names: Vec<&str> = c.params.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["first", "how", "last"]);
        assert_eq!(c.find_param("how").expect("how").one_of, ["a", "b"]);
        let (_dir, graph) = graph("how = \"b\"\nlast = 5");
        let spec = graph.node("n").expect("node n");
        let p: WithShared = NodeEntry::new(&graph, spec, &c).params().expect("read");
        assert_eq!((p.first, p.shared.how.as_str(), p.last), (1, "b", 5));
    }

    fn graph(params: &str) -> (tempfile::TempDir, Graph) {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("g.toml");
        let text = format!(
            "[graph]\nname = \"t\"\n[[node]]\nid = \"n\"\nexec = \"x\"\n[node.params]\n{params}\n"
        );
        std::fs::write(&path, text).expect("graph written");
        let graph = Graph::load(&path).expect("graph loads");
        (dir, graph)
    }

    fn read(params: &str) -> Result<Demo> {
        let (_dir, graph) = graph(params);
        let contract = Contract::new("demo", "").params::<Demo>();
        let spec = graph.node("n").expect("node n");
        NodeEntry::new(&graph, spec, &contract).params()
    }

    #[test]
    fn the_contract_is_derived_from_the_fields() {
        let c = Contract::new("demo", "").params::<Demo>();
        let names: Vec<&str> = c.params.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "rate_hz",
                "magnitude",
                "shape",
                "train",
                "views",
                "seed",
                "loop",
                "port",
                "model",
                "replay",
                "report",
                "bias",
                "beta"
            ]
        );
        let p = |n: &str| c.find_param(n).expect(n);
        let rate = p("rate_hz");
        assert_eq!(rate.kind, ParamKind::Float);
        assert_eq!(rate.default, Some(serde_json::json!(10.0)));
        assert!(!rate.required);
        assert_eq!(rate.help, "frames per second");
        assert!(rate.validate(&toml::Value::Float(-1.0)).is_err());
        assert_eq!(p("magnitude").help, "how the magnitude is scaled");
        assert_eq!(p("magnitude").default, Some(serde_json::json!("linear")));
        assert_eq!(p("magnitude").one_of, ["linear", "sqrt"]);
        assert!(p("rate_hz").one_of.is_empty());
        let shape = p("shape");
        assert!(shape.required);
        assert_eq!(shape.kind, ParamKind::Array);
        assert_eq!(shape.help, "a shape, e.g. [128, 256]");
        assert_eq!(p("train").default, Some(serde_json::json!([2, 4])));
        assert_eq!(p("views").kind, ParamKind::Table);
        assert_eq!(p("views").default, Some(serde_json::json!({})));
        let seed = p("seed");
        assert!(!seed.required);
        assert!(seed.validate(&toml::Value::Float(1.0)).is_err());
        assert!(seed.validate(&toml::Value::Float(0.5)).is_ok());
        assert_eq!(p("port").kind, ParamKind::Int);
        assert_eq!(p("model").kind, ParamKind::Path);
        assert_eq!(p("replay").default, Some(serde_json::json!("")));
        assert_eq!(p("report").kind, ParamKind::String);
        assert!(p("report").required);
        assert!(p("bias").non_finite);
        assert_eq!(p("beta").default, Some(serde_json::json!(0.32)));
    }

    #[test]
    fn reading_takes_the_graph_value_else_the_default_and_resolves_paths() {
        let (dir, graph) = graph("shape = [4, 2]\nreport = \"out/r.json\"\nport = 7\nloop = true");
        let contract = Contract::new("demo", "").params::<Demo>();
        let spec = graph.node("n").expect("node n");
        let p: Demo = NodeEntry::new(&graph, spec, &contract)
            .params()
            .expect("params read");
        assert_eq!(p.rate_hz, 10.0);
        assert_eq!(p.shape, [4, 2]);
        assert_eq!(p.train, [2, 4]);
        assert_eq!(p.seed, None);
        assert!(p.r#loop);
        assert_eq!(p.data_port, 7);
        assert_eq!(p.model, dir.path().join("model.onnx"));
        assert_eq!(p.replay, None);
        assert_eq!(p.report, dir.path().join("out/r.json"));
        assert_eq!(p.bias, 0.0);
        assert_eq!(p.beta, 0.32);
        let p = read("shape = [1]\nreport = \"r\"\nseed = 0.25\nreplay = \"rec\"").expect("read");
        assert_eq!(p.seed, Some(0.25));
        assert!(p.replay.is_some_and(|r| r.ends_with("rec")));
    }

    #[test]
    fn a_value_that_does_not_fit_the_field_names_its_param() {
        match read("shape = [1]\nreport = \"r\"\nport = 70000") {
            Err(Error::Param { name, .. }) => assert_eq!(name, "port"),
            other => panic!("expected a param error, got {other:?}"),
        }
        match read("report = \"r\"") {
            Err(Error::Param { name, message }) => {
                assert_eq!(name, "shape");
                assert!(message.contains("without a default"), "{message}");
            }
            other => panic!("expected a param error, got {other:?}"),
        }
    }
}
