//! A node's contract: the ports and params it accepts, like a GStreamer pad template.
//!
//! Every SDK node prints its contract as JSON when started with `--contract`, so
//! `gradeflow check` can refuse a mismatched graph before anything runs.

use crate::graph::spec::{DTypeSet, Dim};
use crate::tensor::DType;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What a node accepts and produces: its ports and params, printed as JSON for `--contract`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Contract {
    /// The node kind, by convention its binary's name (`gradeflow-tick`); diagnostics name it.
    pub kind: String,
    /// One line on what the node does, printed by `--help`.
    pub summary: String,
    /// The inputs the node reads, each matched by name against its graph entry's inputs.
    pub inputs: Vec<PortContract>,
    /// The outputs the node publishes, each matched by name against its entry's outputs.
    pub outputs: Vec<PortContract>,
    /// The node accepts inputs with any names (e.g. a sink).
    pub any_inputs: bool,
    /// The node publishes whatever outputs its graph entry declares (e.g. a replay of a
    /// recording); their dtypes and shapes are checked at run time.
    #[serde(default)]
    pub any_outputs: bool,
    /// Every param the node takes; a graph param not listed here is refused.
    pub params: Vec<ParamContract>,
    /// The node checks the files its params name (models, …) when asked `--validate`
    /// ([`crate::entry::run_node_validated`]); `gradeflow check` asks it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub validates: bool,
}

/// One input or output of a contract: its name and what it carries.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PortContract {
    /// The port's name, as the graph entry's `inputs.NAME` / `outputs.NAME` spells it.
    pub name: String,
    /// Accepted or produced element types; `None` means any.
    pub dtype: Option<DTypeSet>,
    /// Shape; `None` means any. Symbols match any extent.
    pub shape: Option<Vec<Dim>>,
    /// An input that must be connected, or an output that the entry must declare.
    pub required: bool,
    /// The dtype is given by this (string) param.
    pub dtype_param: Option<String>,
    /// The shape is given by this (integer array) param.
    pub shape_param: Option<String>,
    /// The output has the dtype and shape of this input.
    pub same_as: Option<String>,
}

/// The TOML type a param's value must have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamKind {
    /// A TOML integer.
    Int,
    /// A TOML float; integers are accepted too.
    Float,
    /// A TOML boolean.
    Bool,
    /// A TOML string, optionally one of a fixed set ([`ParamContract::one_of`]).
    String,
    /// A TOML array; a range bounds every number in it.
    Array,
    /// A TOML table, read by the node itself.
    Table,
    /// A file that must exist (relative to the graph file), e.g. a model.
    Path,
}

/// One param of a contract: its name, type, default, range and help.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ParamContract {
    /// The key under the entry's `params`.
    pub name: String,
    /// The TOML type the value must have.
    pub kind: ParamKind,
    /// The graph must set it (it has no default).
    pub required: bool,
    /// The value used when the graph leaves the param unset, as JSON (`None`: no default).
    pub default: Option<serde_json::Value>,
    /// What the param means, with its unit; the derive takes it from the field's doc comment.
    pub help: String,
    /// Smallest accepted value of a number, or of every number in an array.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<Bound>,
    /// Largest accepted value of a number, or of every number in an array.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<Bound>,
    /// NaN and ±inf are refused unless a param says it means something by them.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub non_finite: bool,
    /// The strings a string param accepts (any, when empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub one_of: Vec<String>,
}

/// One end of a param's numeric range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bound {
    /// The bound itself.
    pub value: f64,
    /// Whether `value` itself is accepted.
    pub inclusive: bool,
}

impl Contract {
    /// A contract of node kind `kind` with no ports or params yet; the builders below add them.
    pub fn new(kind: &str, summary: &str) -> Contract {
        Contract {
            kind: kind.into(),
            summary: summary.into(),
            inputs: vec![],
            outputs: vec![],
            any_inputs: false,
            any_outputs: false,
            params: vec![],
            validates: false,
        }
    }

    /// Add an input.
    pub fn input(mut self, port: PortContract) -> Self {
        self.inputs.push(port);
        self
    }

    /// Add an output.
    pub fn output(mut self, port: PortContract) -> Self {
        self.outputs.push(port);
        self
    }

    /// Add a param.
    pub fn param(mut self, param: ParamContract) -> Self {
        self.params.push(param);
        self
    }

    /// Accept any number of inputs with any names.
    pub fn any_inputs(mut self) -> Self {
        self.any_inputs = true;
        self
    }

    /// Publish any outputs the graph declares.
    pub fn any_outputs(mut self) -> Self {
        self.any_outputs = true;
        self
    }

    /// The param called `name`, if the contract has one.
    pub fn find_param(&self, name: &str) -> Option<&ParamContract> {
        self.params.iter().find(|p| p.name == name)
    }
}

impl PortContract {
    /// A required port of any dtype and shape; the builders below narrow it.
    pub fn new(name: &str) -> PortContract {
        PortContract {
            name: name.into(),
            dtype: None,
            shape: None,
            required: true,
            dtype_param: None,
            shape_param: None,
            same_as: None,
        }
    }

    /// Accept (or produce) only `d`.
    pub fn dtype(mut self, d: DType) -> Self {
        self.dtype = Some(DTypeSet::One(d));
        self
    }

    /// Accept any of the dtypes `d`.
    pub fn dtypes(mut self, d: &[DType]) -> Self {
        self.dtype = Some(DTypeSet::Any(d.to_vec()));
        self
    }

    /// Accept only this shape (symbols match any extent, consistently within the node).
    pub fn shape(mut self, dims: Vec<Dim>) -> Self {
        self.shape = Some(dims);
        self
    }

    /// An input that may be left unconnected, or an output the entry need not declare.
    pub fn optional(mut self) -> Self {
        self.required = false;
        self
    }

    /// The output's dtype is the string param `param` (the entry's declared dtype must equal
    /// it).
    pub fn dtype_from_param(mut self, param: &str) -> Self {
        self.dtype_param = Some(param.into());
        self
    }

    /// The output's shape is the integer array param `param` (the declared shape must equal
    /// it).
    pub fn shape_from_param(mut self, param: &str) -> Self {
        self.shape_param = Some(param.into());
        self
    }

    /// The output has the dtype and shape of input `input` (which its declaration must equal).
    pub fn same_as(mut self, input: &str) -> Self {
        self.same_as = Some(input.into());
        self
    }
}

impl ParamContract {
    /// A param of `kind`, optional, with no default, range or help yet.
    pub fn of(name: &str, kind: ParamKind) -> ParamContract {
        ParamContract {
            name: name.into(),
            kind,
            required: false,
            default: None,
            help: String::new(),
            min: None,
            max: None,
            non_finite: false,
            one_of: vec![],
        }
    }
    /// An integer param.
    pub fn int(name: &str) -> Self {
        Self::of(name, ParamKind::Int)
    }
    /// A float param (an integer value is accepted too).
    pub fn float(name: &str) -> Self {
        Self::of(name, ParamKind::Float)
    }
    /// A boolean param.
    pub fn bool(name: &str) -> Self {
        Self::of(name, ParamKind::Bool)
    }
    /// A string param.
    pub fn string(name: &str) -> Self {
        Self::of(name, ParamKind::String)
    }
    /// An array param.
    pub fn array(name: &str) -> Self {
        Self::of(name, ParamKind::Array)
    }
    /// A table param.
    pub fn table(name: &str) -> Self {
        Self::of(name, ParamKind::Table)
    }
    /// A path param: a file, relative to the graph file, that `gradeflow check` requires to exist.
    pub fn path(name: &str) -> Self {
        Self::of(name, ParamKind::Path)
    }

    /// The graph must set this param.
    pub fn required(mut self) -> Self {
        self.required = true;
        self
    }

    /// The value used when the graph leaves the param unset (a value that does not serialise
    /// leaves it without one).
    pub fn default(mut self, v: impl Serialize) -> Self {
        self.default = serde_json::to_value(v).ok();
        self
    }

    /// What the param means, with its unit (`--contract` prints it; diagnostics quote it).
    pub fn help(mut self, h: &str) -> Self {
        self.help = h.into();
        self
    }

    /// Accept values ≥ `v`.
    pub fn min(mut self, v: f64) -> Self {
        self.min = Some(Bound {
            value: v,
            inclusive: true,
        });
        self
    }

    /// Accept values > `v`.
    pub fn above(mut self, v: f64) -> Self {
        self.min = Some(Bound {
            value: v,
            inclusive: false,
        });
        self
    }

    /// Accept values ≤ `v`.
    pub fn max(mut self, v: f64) -> Self {
        self.max = Some(Bound {
            value: v,
            inclusive: true,
        });
        self
    }

    /// Accept values < `v`.
    pub fn below(mut self, v: f64) -> Self {
        self.max = Some(Bound {
            value: v,
            inclusive: false,
        });
        self
    }

    /// Accept values in `[min, max]`.
    pub fn range(self, min: f64, max: f64) -> Self {
        self.min(min).max(max)
    }

    /// Accept NaN and ±inf (a float param that gives them a meaning).
    pub fn allow_non_finite(mut self) -> Self {
        self.non_finite = true;
        self
    }

    /// Accept only these strings (a mode, a profile).
    pub fn one_of(mut self, choices: &[&str]) -> Self {
        self.one_of = choices.iter().map(|c| c.to_string()).collect();
        self
    }

    /// Whether a TOML value has this param's kind (ints are accepted as floats).
    fn accepts(&self, v: &toml::Value) -> bool {
        use toml::Value as V;
        matches!(
            (self.kind, v),
            (ParamKind::Int, V::Integer(_))
                | (ParamKind::Float, V::Float(_) | V::Integer(_))
                | (ParamKind::Bool, V::Boolean(_))
                | (ParamKind::String | ParamKind::Path, V::String(_))
                | (ParamKind::Array, V::Array(_))
                | (ParamKind::Table, V::Table(_))
        )
    }

    /// Why a graph's value for this param is refused, if it is: its kind, then its range,
    /// finiteness or choices. `gradeflow check` and the node at start both ask this.
    pub fn validate(&self, v: &toml::Value) -> Result<(), String> {
        if !self.accepts(v) {
            return Err(format!("expected {:?}, got {}", self.kind, v.type_str()));
        }
        match v {
            toml::Value::String(s) if !self.one_of.is_empty() && !self.one_of.contains(s) => Err(
                format!("must be one of {}, got {s:?}", self.one_of.join(", ")),
            ),
            toml::Value::Array(items) => items.iter().enumerate().try_for_each(|(i, x)| {
                self.check_number(x)
                    .map_err(|why| format!("element {i}: {why}"))
            }),
            x => self.check_number(x),
        }
    }

    fn check_number(&self, v: &toml::Value) -> Result<(), String> {
        // Floats as Rust writes them short (`1e300`, `NaN`), not TOML's full decimal.
        let (x, v) = match v {
            toml::Value::Integer(i) => (*i as f64, i.to_string()),
            toml::Value::Float(f) => (*f, format!("{f:?}")),
            _ => return Ok(()),
        };
        if !x.is_finite() {
            return if self.non_finite {
                Ok(())
            } else {
                Err(format!("must be a finite number, got {v}"))
            };
        }
        let low = self
            .min
            .is_some_and(|b| x < b.value || (!b.inclusive && x == b.value));
        let high = self
            .max
            .is_some_and(|b| x > b.value || (!b.inclusive && x == b.value));
        if low || high {
            return Err(format!("must be {}, got {v}", self.range_text()));
        }
        Ok(())
    }

    /// `≥ 0`, `> 0 and ≤ 1`, … as a diagnostic says it.
    fn range_text(&self) -> String {
        let lo = self.min.map(|b| {
            let op = if b.inclusive { "≥" } else { ">" };
            format!("{op} {}", b.value)
        });
        let hi = self.max.map(|b| {
            let op = if b.inclusive { "≤" } else { "<" };
            format!("{op} {}", b.value)
        });
        match (lo, hi) {
            (Some(l), Some(h)) => format!("{l} and {h}"),
            (Some(x), None) | (None, Some(x)) => x,
            (None, None) => "in range".into(),
        }
    }
}

/// Why a node refuses its graph entry, found by its validation hook.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Refusal {
    /// The offending key within the node's entry (`params.model`, `inputs.guidance`), so
    /// `gradeflow check` can point at its line; `None` for the entry as a whole.
    pub key: Option<String>,
    /// Why, in words; `Display` prefixes the key.
    pub message: String,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.key {
            Some(k) => write!(f, "{k}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for Refusal {}

impl Refusal {
    /// A refusal of param `name` (key `params.NAME`).
    pub fn param(name: &str, message: impl Into<String>) -> Refusal {
        Refusal {
            key: Some(format!("params.{name}")),
            message: message.into(),
        }
    }

    /// A refusal of input `name` (key `inputs.NAME`).
    pub fn input(name: &str, message: impl Into<String>) -> Refusal {
        Refusal {
            key: Some(format!("inputs.{name}")),
            message: message.into(),
        }
    }

    /// A refusal of output `name` (key `outputs.NAME`).
    pub fn output(name: &str, message: impl Into<String>) -> Refusal {
        Refusal {
            key: Some(format!("outputs.{name}")),
            message: message.into(),
        }
    }
}

/// One tensor inside a port's flat tensor, which several named tensors are packed into.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Part {
    /// The tensor's name (a model input or output).
    pub name: String,
    /// Its shape; its elements follow the previous part's in the flat tensor.
    pub shape: Vec<usize>,
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {:?}", self.name, self.shape)
    }
}

/// What a node answers to `--validate`: its verdict, and how it packs or unpacks tensors
/// on its ports, which `gradeflow check` compares across every edge.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Validation {
    /// Why the node refuses its entry, if it does.
    pub refusal: Option<Refusal>,
    /// Input name → the parts the node splits it into, in order.
    #[serde(default)]
    pub inputs: BTreeMap<String, Vec<Part>>,
    /// Output name → the parts the node packs into it, in order.
    #[serde(default)]
    pub outputs: BTreeMap<String, Vec<Part>>,
}

/// Why a consumer that unpacks `want` cannot read what a producer packs as `got`, naming
/// the first part that differs in name, shape or place.
pub fn compare_parts(got: &[Part], want: &[Part]) -> Result<(), String> {
    let list = |p: &[Part]| {
        p.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let first_difference = got
        .iter()
        .zip(want)
        .position(|(g, w)| g != w)
        .or((got.len() != want.len()).then(|| got.len().min(want.len())));
    match first_difference {
        None => Ok(()),
        Some(i) => Err(format!(
            "part {i} differs: the producer packs [{}], this node unpacks [{}]",
            list(got),
            list(want)
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::ParamContract;
    use toml::Value;

    #[test]
    fn ranges_are_inclusive_or_exclusive_and_floats_must_be_finite() {
        let rate = ParamContract::float("rate_hz").min(0.0);
        assert!(rate.validate(&Value::Float(0.0)).is_ok());
        assert!(rate.validate(&Value::Integer(3)).is_ok());
        assert!(rate.validate(&Value::Float(-10.0)).is_err());
        assert!(rate.validate(&Value::Float(f64::NAN)).is_err());
        assert!(rate.validate(&Value::Float(f64::INFINITY)).is_err());
        let p = ParamContract::float("p").above(0.0).below(1.0);
        assert!(p.validate(&Value::Float(0.0)).is_err());
        assert!(p.validate(&Value::Float(0.5)).is_ok());
        assert!(p.validate(&Value::Float(1.0)).is_err());
        let any = ParamContract::float("x").allow_non_finite();
        assert!(any.validate(&Value::Float(f64::NAN)).is_ok());
        let dims = ParamContract::array("shape").min(1.0);
        let shape = |d: &[i64]| Value::Array(d.iter().map(|&x| Value::Integer(x)).collect());
        assert!(dims.validate(&shape(&[4, 1])).is_ok());
        let err = dims.validate(&shape(&[4, -1])).unwrap_err();
        assert!(err.contains("element 1"), "{err}");
        assert!(rate.validate(&Value::String("fast".into())).is_err());
    }

    #[test]
    fn a_string_with_choices_accepts_only_those() {
        let mode = ParamContract::string("mode").one_of(&["sim", "replay"]);
        assert!(mode.validate(&Value::String("replay".into())).is_ok());
        let err = mode.validate(&Value::String("live".into())).unwrap_err();
        assert_eq!(err, "must be one of sim, replay, got \"live\"");
        assert!(
            ParamContract::string("any")
                .validate(&Value::String("x".into()))
                .is_ok()
        );
    }
}
