//! Graph validation, in two passes:
//! - [`check_structure`] needs only the file: ids, connections, cycles, port dtype/shape
//!   ([`structure`]).
//! - [`check_environment`] also resolves executables and asks each for its [`Contract`]
//!   ([`environment`]), then checks params (kinds, ranges), required inputs, files and port
//!   types against it ([`contract`]), and lets validating nodes check their model files
//!   ([`super::validation`]).
//!
//! [`Contract`]: crate::contract::Contract

pub mod contract;
pub mod environment;
pub mod structure;

pub use contract::check_contract;
pub use environment::check_environment;
pub use structure::{RESERVED_ENV_PREFIX, check_structure, port_accepts};
