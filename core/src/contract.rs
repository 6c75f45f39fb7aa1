//! A node's contract: the ports and params it accepts, like a GStreamer pad template.
//!
//! Every SDK node prints its contract as JSON when started with `--contract`, so
//! `gradeflow check` can refuse a mismatched graph before anything runs.

use crate::graph::spec::{DTypeSet, Dim};
use crate::tensor::DType;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Contract {
    pub kind: String,
    pub summary: String,
    pub inputs: Vec<PortContract>,
    pub outputs: Vec<PortContract>,
    /// The node accepts inputs with any names (e.g. a sink).
    pub any_inputs: bool,
    /// The node publishes whatever outputs its graph entry declares (e.g. a replay of a
    /// recording); their dtypes and shapes are checked at run time.
    #[serde(default)]
    pub any_outputs: bool,
    pub params: Vec<ParamContract>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PortContract {
    pub name: String,
    /// Accepted or produced element types; `None` means any.
    pub dtype: Option<DTypeSet>,
    /// Shape; `None` means any. Symbols match any extent.
    pub shape: Option<Vec<Dim>>,
    pub required: bool,
    /// The dtype is given by this (string) param.
    pub dtype_param: Option<String>,
    /// The shape is given by this (integer array) param.
    pub shape_param: Option<String>,
    /// The output has the dtype and shape of this input.
    pub same_as: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamKind {
    Int,
    Float,
    Bool,
    String,
    Array,
    Table,
    /// A file that must exist (relative to the graph file), e.g. a model.
    Path,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ParamContract {
    pub name: String,
    pub kind: ParamKind,
    pub required: bool,
    pub default: Option<serde_json::Value>,
    pub help: String,
}

impl Contract {
    pub fn new(kind: &str, summary: &str) -> Contract {
        Contract {
            kind: kind.into(),
            summary: summary.into(),
            inputs: vec![],
            outputs: vec![],
            any_inputs: false,
            any_outputs: false,
            params: vec![],
        }
    }

    pub fn input(mut self, port: PortContract) -> Self {
        self.inputs.push(port);
        self
    }

    pub fn output(mut self, port: PortContract) -> Self {
        self.outputs.push(port);
        self
    }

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

    pub fn find_param(&self, name: &str) -> Option<&ParamContract> {
        self.params.iter().find(|p| p.name == name)
    }
}

impl PortContract {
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

    pub fn dtype(mut self, d: DType) -> Self {
        self.dtype = Some(DTypeSet::One(d));
        self
    }

    pub fn dtypes(mut self, d: &[DType]) -> Self {
        self.dtype = Some(DTypeSet::Any(d.to_vec()));
        self
    }

    pub fn shape(mut self, dims: Vec<Dim>) -> Self {
        self.shape = Some(dims);
        self
    }

    pub fn optional(mut self) -> Self {
        self.required = false;
        self
    }

    pub fn dtype_from_param(mut self, param: &str) -> Self {
        self.dtype_param = Some(param.into());
        self
    }

    pub fn shape_from_param(mut self, param: &str) -> Self {
        self.shape_param = Some(param.into());
        self
    }

    pub fn same_as(mut self, input: &str) -> Self {
        self.same_as = Some(input.into());
        self
    }
}

impl ParamContract {
    fn of(name: &str, kind: ParamKind) -> ParamContract {
        ParamContract {
            name: name.into(),
            kind,
            required: false,
            default: None,
            help: String::new(),
        }
    }
    pub fn int(name: &str) -> Self {
        Self::of(name, ParamKind::Int)
    }
    pub fn float(name: &str) -> Self {
        Self::of(name, ParamKind::Float)
    }
    pub fn bool(name: &str) -> Self {
        Self::of(name, ParamKind::Bool)
    }
    pub fn string(name: &str) -> Self {
        Self::of(name, ParamKind::String)
    }
    pub fn array(name: &str) -> Self {
        Self::of(name, ParamKind::Array)
    }
    pub fn table(name: &str) -> Self {
        Self::of(name, ParamKind::Table)
    }
    pub fn path(name: &str) -> Self {
        Self::of(name, ParamKind::Path)
    }

    pub fn required(mut self) -> Self {
        self.required = true;
        self
    }

    pub fn default(mut self, v: impl Serialize) -> Self {
        self.default = serde_json::to_value(v).ok();
        self
    }

    pub fn help(mut self, h: &str) -> Self {
        self.help = h.into();
        self
    }

    /// Whether a TOML value has this param's kind (ints are accepted as floats).
    pub fn accepts(&self, v: &toml::Value) -> bool {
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
}
