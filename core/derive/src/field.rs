//! One field of a param struct, as its `#[param(...)]` attribute and doc comment declare it.

use syn::ext::IdentExt;
use syn::spanned::Spanned;
use syn::{Attribute, Expr, Lit, LitStr, Meta, Type};

/// What the attribute accepts, for the message that refuses anything else.
const KEYS: &str = "default, min, max, above, below, allow_non_finite, one_of, help, name, path, \
                    need_not_exist, flatten";

/// How a field's value reaches the node.
pub enum Reading {
    /// Deserialised as the field's type (`ParamType` gives its kind).
    Value,
    /// A file relative to the graph file, which must exist (kind `path`).
    Path,
    /// A file relative to the graph file that need not exist yet, e.g. one the node
    /// writes (kind `string`).
    PathNeedNotExist,
}

/// One numeric bound: the `ParamContract` builder that sets it (`min`, …), and its value.
pub struct Bound {
    pub method: syn::Ident,
    pub value: Expr,
}

pub struct Field {
    pub ident: syn::Ident,
    pub ty: Type,
    /// The param's name in the graph (the field's, unless `name = "..."`).
    pub name: LitStr,
    pub default: Option<Expr>,
    pub bounds: Vec<Bound>,
    pub allow_non_finite: bool,
    /// The strings a string param accepts: `["sim", "replay"]`.
    pub one_of: Option<Expr>,
    pub help: String,
    pub reading: Reading,
    /// `#[param(flatten)]`: the field is another param struct whose params are this
    /// struct's too, so a set of params several nodes share is declared once.
    pub flatten: bool,
}

impl Field {
    pub fn parse(field: &syn::Field) -> syn::Result<Field> {
        let ident = field
            .ident
            .clone()
            .ok_or_else(|| syn::Error::new(field.span(), "a param needs a named field"))?;
        let mut parsed = Field {
            name: LitStr::new(&ident.unraw().to_string(), ident.span()),
            ident,
            ty: field.ty.clone(),
            default: None,
            bounds: vec![],
            allow_non_finite: false,
            one_of: None,
            help: doc_text(&field.attrs),
            reading: Reading::Value,
            flatten: false,
        };
        let (mut path, mut need_not_exist) = (false, false);
        for attr in field.attrs.iter().filter(|a| a.path().is_ident("param")) {
            attr.parse_nested_meta(|meta| {
                let key = meta
                    .path
                    .get_ident()
                    .map(|i| i.to_string())
                    .unwrap_or_default();
                match key.as_str() {
                    // A bare `default` is the type's `Default` (an empty string, map, list).
                    "default" if meta.input.peek(syn::Token![=]) => {
                        parsed.default = Some(meta.value()?.parse()?)
                    }
                    "default" => {
                        parsed.default =
                            Some(syn::parse_quote!(::core::default::Default::default()))
                    }
                    "min" | "max" | "above" | "below" => parsed.bounds.push(Bound {
                        method: syn::Ident::new(&key, meta.path.span()),
                        value: meta.value()?.parse()?,
                    }),
                    "allow_non_finite" => parsed.allow_non_finite = true,
                    "one_of" => parsed.one_of = Some(meta.value()?.parse()?),
                    "help" => parsed.help = meta.value()?.parse::<LitStr>()?.value(),
                    "name" => parsed.name = meta.value()?.parse()?,
                    "path" => path = true,
                    "need_not_exist" => need_not_exist = true,
                    "flatten" => parsed.flatten = true,
                    _ => {
                        return Err(meta.error(format!("unknown param attribute; expected {KEYS}")));
                    }
                }
                Ok(())
            })?;
        }
        if parsed.flatten {
            // The flattened struct declares its own params; nothing here may reshape them.
            let only = field
                .attrs
                .iter()
                .filter(|a| a.path().is_ident("param"))
                .count()
                == 1
                && !path
                && !need_not_exist
                && parsed.default.is_none()
                && parsed.bounds.is_empty()
                && parsed.one_of.is_none()
                && !parsed.allow_non_finite
                && parsed.ident.unraw() == parsed.name.value();
            if !only {
                return Err(syn::Error::new(
                    parsed.ident.span(),
                    "#[param(flatten)] takes no other param attribute: the flattened struct declares its params",
                ));
            }
            return Ok(parsed);
        }
        parsed.reading = match (path, need_not_exist) {
            (false, false) => Reading::Value,
            (true, false) => Reading::Path,
            (true, true) => Reading::PathNeedNotExist,
            (false, true) => {
                return Err(syn::Error::new(
                    parsed.ident.span(),
                    "need_not_exist applies to a path param: write #[param(path, need_not_exist)]",
                ));
            }
        };
        if !matches!(parsed.reading, Reading::Value) && !parsed.bounds.is_empty() {
            return Err(syn::Error::new(
                parsed.ident.span(),
                "a path param has no numeric range",
            ));
        }
        if !matches!(parsed.reading, Reading::Value) && parsed.one_of.is_some() {
            return Err(syn::Error::new(
                parsed.ident.span(),
                "a path param has no fixed choices",
            ));
        }
        Ok(parsed)
    }
}

/// The doc comment as one line of help: its lines trimmed and joined by spaces.
fn doc_text(attrs: &[Attribute]) -> String {
    let lines = attrs.iter().filter_map(|a| match &a.meta {
        Meta::NameValue(nv) if nv.path.is_ident("doc") => match &nv.value {
            Expr::Lit(syn::ExprLit {
                lit: Lit::Str(s), ..
            }) => Some(s.value()),
            _ => None,
        },
        _ => None,
    });
    let words: Vec<String> = lines
        .map(|l| l.trim().to_string())
        .filter(|l| !l.is_empty())
        .collect();
    words.join(" ")
}
