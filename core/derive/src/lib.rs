//! `#[derive(Params)]`: a node's param struct declares each param once. The derive writes
//! the struct's `gradeflow_core::params::Params` impl: the contract's params (name, kind from
//! the field's type, default, range, help from the doc comment) and the one call that reads
//! them all. See `gradeflow_core::params` for the attributes.

#![warn(missing_docs)]

mod field;

use field::{Field, Reading};
use proc_macro::TokenStream;
use quote::{quote, quote_spanned};
use syn::spanned::Spanned;
use syn::{Data, DeriveInput, Fields, parse_macro_input};

/// Derive `gradeflow_core::params::Params` for a struct with named fields: one param per field,
/// shaped by its `#[param(...)]` attribute (`default`, `min`, `max`, `above`, `below`,
/// `allow_non_finite`, `one_of`, `path`, `need_not_exist`, `name`, `help`), its help taken from
/// the doc comment; a `#[param(flatten)]` field is a param struct whose params are added. An
/// unknown attribute, or a struct without named fields, is a compile error at its span. See `gradeflow_core::params` for what each attribute means.
#[proc_macro_derive(Params, attributes(param))]
pub fn derive_params(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    expand(&input)
        .unwrap_or_else(syn::Error::into_compile_error)
        .into()
}

fn expand(input: &DeriveInput) -> syn::Result<proc_macro2::TokenStream> {
    let named = match &input.data {
        Data::Struct(s) => match &s.fields {
            Fields::Named(named) => named,
            _ => return Err(not_named(input)),
        },
        _ => return Err(not_named(input)),
    };
    let fields: Vec<Field> = named
        .named
        .iter()
        .map(Field::parse)
        .collect::<syn::Result<_>>()?;
    let contracts = fields.iter().map(contract);
    let reads = fields.iter().map(read);
    let ident = &input.ident;
    let (generics, ty_generics, where_clause) = input.generics.split_for_impl();
    Ok(quote! {
        impl #generics ::gradeflow_core::params::Params for #ident #ty_generics #where_clause {
            // A bound is written as the field's number (`0`, `1.5`) and stored as an f64.
            #[allow(clippy::unnecessary_cast)]
            fn contracts() -> ::std::vec::Vec<::gradeflow_core::contract::ParamContract> {
                <[::std::vec::Vec<::gradeflow_core::contract::ParamContract>]>::concat(&[
                    #(#contracts),*
                ])
            }

            fn read(
                entry: &::gradeflow_core::entry::NodeEntry<'_>,
            ) -> ::gradeflow_core::Result<Self> {
                ::std::result::Result::Ok(Self { #(#reads),* })
            }
        }
    })
}

fn not_named(input: &DeriveInput) -> syn::Error {
    syn::Error::new(
        input.ident.span(),
        "Params derives only on a struct with named fields (one per param)",
    )
}

/// The field's `ParamContract`s (one, or a flattened struct's), built by the helpers in
/// `gradeflow_core::params::derive`.
fn contract(f: &Field) -> proc_macro2::TokenStream {
    let (ty, name, help) = (&f.ty, &f.name, &f.help);
    let helpers = quote!(::gradeflow_core::params::derive);
    if f.flatten {
        return quote!(<#ty as ::gradeflow_core::params::Params>::contracts());
    }
    let default_type = match f.reading {
        Reading::Value => quote!(<#ty as ::gradeflow_core::params::ParamType>::Default),
        Reading::Path | Reading::PathNeedNotExist => quote!(&'static str),
    };
    // Spanned at the default, so a default of the wrong type is reported where it is written.
    let default = match &f.default {
        Some(d) => quote_spanned!(d.span()=> ::std::option::Option::Some({
            let default: #default_type = #d;
            default
        })),
        None => quote!(::std::option::Option::None),
    };
    let declared = match f.reading {
        Reading::Value => quote!(#helpers::value::<#ty>(#name, #default)),
        Reading::Path => quote!(#helpers::path::<#ty>(#name, true, #default)),
        Reading::PathNeedNotExist => quote!(#helpers::path::<#ty>(#name, false, #default)),
    };
    let bounds = f.bounds.iter().map(|b| {
        let (method, value) = (&b.method, &b.value);
        quote_spanned!(value.span()=> .#method((#value) as f64))
    });
    let non_finite = f.allow_non_finite.then(|| quote!(.allow_non_finite()));
    // Through a helper that takes only string fields, so choices on a number do not compile.
    let declared = match &f.one_of {
        Some(choices) => {
            quote_spanned!(choices.span()=> #helpers::one_of::<#ty>(#declared, &#choices))
        }
        None => declared,
    };
    quote!(::std::vec![#declared #(#bounds)* #non_finite .help(#help)])
}

/// The field's value, read from the node's graph entry.
fn read(f: &Field) -> proc_macro2::TokenStream {
    let (ident, ty, name) = (&f.ident, &f.ty, &f.name);
    let helpers = quote!(::gradeflow_core::params::derive);
    if f.flatten {
        return quote!(#ident: <#ty as ::gradeflow_core::params::Params>::read(entry)?);
    }
    match f.reading {
        Reading::Value => quote!(#ident: #helpers::read::<#ty>(entry, #name)?),
        Reading::Path | Reading::PathNeedNotExist => {
            quote!(#ident: #helpers::read_path::<#ty>(entry, #name)?)
        }
    }
}
