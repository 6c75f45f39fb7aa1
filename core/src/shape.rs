//! Fitting a shape against a declared one: the one rule behind every shape check, whether
//! the shape is a frame's concrete extents, a model's, or a graph's symbolic declaration.
//!
//! A fixed extent fits only itself. A symbol in the declared shape matches any extent; with
//! [`Bindings`] it binds on first use, so `["H", "W"]` must agree across every shape fitted
//! with the same bindings. Whether a symbol in the *fitted* shape fits a fixed declared
//! extent depends on the question: a producer's symbol may turn out to fit (the graph check,
//! [`Symbolic::MayFit`]), but a model that takes exactly `[1, 3, 64, 64]` cannot be promised
//! it ([`Symbolic::Refused`]).
//!
//! Its callers: the graph checker's `port_accepts` (an input's expected shape against its
//! producer's declaration), a published frame against its output's declaration, a received
//! frame against its producer's, and a node's model shape against the graph's declaration
//! (`NodeEntry::expect_output_shape`, the fft node's planned spectrum).

#![warn(missing_docs)]

use crate::graph::Dim;
use std::collections::HashMap;
use std::fmt;

/// One extent as a fitting sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extent<'a> {
    /// A known extent.
    Fixed(u64),
    /// A named extent (`"H"`), known only at run time.
    Symbol(&'a str),
}

impl fmt::Display for Extent<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Extent::Fixed(v) => write!(f, "{v}"),
            Extent::Symbol(s) => f.write_str(s),
        }
    }
}

/// A dimension of any of the shape types the SDK meets: frame headers (`u64`), model shapes
/// (`usize`), graph declarations ([`Dim`]). Fitting borrows them as they are, so a frame's
/// shape is checked without building a `Vec` per frame.
pub trait AsExtent {
    /// This dimension as an extent.
    fn extent(&self) -> Extent<'_>;
}

impl AsExtent for u64 {
    fn extent(&self) -> Extent<'_> {
        Extent::Fixed(*self)
    }
}

impl AsExtent for usize {
    fn extent(&self) -> Extent<'_> {
        Extent::Fixed(*self as u64)
    }
}

impl AsExtent for Dim {
    fn extent(&self) -> Extent<'_> {
        match self {
            Dim::Fixed(v) => Extent::Fixed(*v),
            Dim::Symbol(s) => Extent::Symbol(s),
        }
    }
}

/// Whether a symbol in the fitted shape fits a fixed declared extent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Symbolic {
    /// It may: the extent is only known at run time, where it is checked again.
    MayFit,
    /// It does not: the declared extent must be promised.
    Refused,
}

/// What the declared shape's symbols stand for, shared by every shape one node fits.
pub type Bindings = HashMap<String, Dim>;

/// Why a shape does not fit; the words are the graph checker's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mismatch {
    /// The shapes have different numbers of dimensions.
    Rank {
        /// Dimensions declared.
        declared: usize,
        /// Dimensions of the fitted shape.
        actual: usize,
    },
    /// Dimension `index` differs.
    Dim {
        /// Which dimension, outermost 0.
        index: usize,
        /// What was declared there (a symbol's binding, where it was bound).
        declared: String,
        /// What the fitted shape has there.
        actual: String,
    },
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Mismatch::Rank { declared, actual } => write!(f, "rank {declared} vs {actual}"),
            Mismatch::Dim {
                index,
                declared,
                actual,
            } => write!(f, "dim {index}: {declared} vs {actual}"),
        }
    }
}

impl std::error::Error for Mismatch {}

/// Fit `actual` against `declared`. Without `bindings` each declared symbol matches any
/// extent on its own (a frame checked against its port, where the check must not allocate).
pub fn fit<D: AsExtent, A: AsExtent>(
    declared: &[D],
    actual: &[A],
    mut bindings: Option<&mut Bindings>,
    symbolic: Symbolic,
) -> Result<(), Mismatch> {
    if declared.len() != actual.len() {
        return Err(Mismatch::Rank {
            declared: declared.len(),
            actual: actual.len(),
        });
    }
    for (index, (d, a)) in declared.iter().zip(actual).enumerate() {
        let a = a.extent();
        let bound;
        let want = match (d.extent(), bindings.as_deref_mut()) {
            (Extent::Symbol(s), Some(b)) => match b.get(s) {
                Some(dim) => {
                    bound = dim.clone();
                    bound.extent()
                }
                None => {
                    b.insert(s.to_string(), owned(a));
                    continue;
                }
            },
            (Extent::Symbol(_), None) => continue,
            (fixed, _) => fixed,
        };
        let fits = match (want, a) {
            (Extent::Fixed(w), Extent::Fixed(g)) => w == g,
            (Extent::Fixed(_), Extent::Symbol(_)) => symbolic == Symbolic::MayFit,
            (Extent::Symbol(_), _) => true,
        };
        if !fits {
            return Err(Mismatch::Dim {
                index,
                declared: want.to_string(),
                actual: a.to_string(),
            });
        }
    }
    Ok(())
}

fn owned(e: Extent<'_>) -> Dim {
    match e {
        Extent::Fixed(v) => Dim::Fixed(v),
        Extent::Symbol(s) => Dim::Symbol(s.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::OutputSpec;
    use crate::graph::check::port_accepts;
    use crate::tensor::DType;

    fn dims(spec: &[&str]) -> Vec<Dim> {
        spec.iter()
            .map(|s| match s.parse() {
                Ok(v) => Dim::Fixed(v),
                Err(_) => Dim::Symbol(s.to_string()),
            })
            .collect()
    }

    #[test]
    fn fixed_extents_fit_only_themselves() {
        assert_eq!(fit(&[4u64, 3], &[4u64, 3], None, Symbolic::Refused), Ok(()));
        let err = fit(&[4u64, 3], &[4u64, 2], None, Symbolic::Refused).unwrap_err();
        assert_eq!(err.to_string(), "dim 1: 3 vs 2");
        let err = fit(&[4u64], &[4u64, 1], None, Symbolic::Refused).unwrap_err();
        assert_eq!(err.to_string(), "rank 1 vs 2");
    }

    #[test]
    fn a_declared_symbol_matches_any_extent_and_binds_when_asked() {
        let declared = dims(&["N", "N"]);
        assert_eq!(fit(&declared, &[2u64, 3], None, Symbolic::Refused), Ok(()));
        let mut b = Bindings::default();
        let err = fit(&declared, &[2u64, 3], Some(&mut b), Symbolic::Refused).unwrap_err();
        assert_eq!(err.to_string(), "dim 1: 2 vs 3");
        // Bindings carry over to the next shape of the same node.
        let mut b = Bindings::default();
        fit(
            &dims(&["H", "W"]),
            &[8u64, 6],
            Some(&mut b),
            Symbolic::Refused,
        )
        .unwrap();
        assert_eq!(b.get("W"), Some(&Dim::Fixed(6)));
        let err = fit(&dims(&["W"]), &[5u64], Some(&mut b), Symbolic::Refused).unwrap_err();
        assert_eq!(err.to_string(), "dim 0: 6 vs 5");
    }

    #[test]
    fn a_symbol_in_the_fitted_shape_fits_a_fixed_extent_only_when_it_may() {
        let got = dims(&["1", "C", "64"]);
        assert_eq!(fit(&[1usize, 3, 64], &got, None, Symbolic::MayFit), Ok(()));
        let err = fit(&[1usize, 3, 64], &got, None, Symbolic::Refused).unwrap_err();
        assert_eq!(err.to_string(), "dim 1: 3 vs C");
    }

    /// The graph checker reports a mismatch in these words inside its own sentence, and
    /// keeps one node's bindings across its inputs.
    #[test]
    fn the_graph_checker_fits_with_bindings_that_carry_across_inputs() {
        let out = |shape: &[&str]| OutputSpec {
            dtype: DType::F32,
            shape: dims(shape),
            max_bytes: None,
        };
        let mut b = Bindings::default();
        let want = dims(&["N", "3"]);
        assert_eq!(
            port_accepts(None, Some(&want), &out(&["8", "3"]), &mut b),
            Ok(())
        );
        let err = port_accepts(None, Some(&want), &out(&["9", "3"]), &mut b).unwrap_err();
        assert_eq!(
            err,
            "shape mismatch: expects [N, 3], producer outputs [9, 3] (dim 0: 8 vs 9)"
        );
        // A producer's own symbol may turn out to fit: it is checked again per frame.
        let symbolic = port_accepts(None, Some(&want), &out(&["M", "C"]), &mut b.clone());
        assert_eq!(symbolic, Ok(()));
    }
}
