//! Control images for GRADE's RGB guidance (issue 16, deliverable 3): what the guidance
//! does when the image carries no scene (`blank`, `overexposed`), a badly corrupted one
//! (`noise`), or the smoke's mean veil without its depth cue (`haze`). Each feeds the
//! `rgb_guidance` node in place of the camera image, as its own method row of
//! `graphs/eval.toml`.
//!
//! The node is [`node`] ([`contract`], [`validate`], [`run`]); the images are [`Mode`]'s
//! ([`mode`]) and [`haze`]'s, in linear light through [`srgb`].

#![warn(missing_docs)]

pub mod haze;
pub mod mode;
pub mod node;
pub mod srgb;

pub use mode::Mode;
pub use node::{contract, run, validate};
