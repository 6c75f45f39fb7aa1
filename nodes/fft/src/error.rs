//! Errors of the radar processing: every bad input is reported, never a panic, because the
//! node runs unattended and a malformed frame must not take the graph down.

use crate::processor::Axis;

/// What can go wrong when building a [`Processor`](crate::Processor) or feeding it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FftError {
    /// A buffer does not hold the number of elements its shape requires.
    #[error("{what}: expected {expected} elements, got {got}")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// Elements the shape requires.
        expected: usize,
        /// Elements given.
        got: usize,
    },
    /// The DCA1000 layout packs samples in groups of two, so the int16 count must be a
    /// multiple of 4.
    #[error("IIQQ data must hold a multiple of 4 int16 values (2 complex samples), got {0}")]
    IiqqLength(usize),
    /// An axis of the input frame is empty.
    #[error("the {0} axis is empty")]
    EmptyAxis(Axis),
    /// A padded size is smaller than the axis it pads (xwr would crop; we refuse, because a
    /// crop silently discards data).
    #[error("{axis} size {size} is smaller than the axis ({len}); padding cannot crop")]
    Padding {
        /// The padded axis.
        axis: Axis,
        /// The requested size.
        size: usize,
        /// The axis length before padding.
        len: usize,
    },
    /// The spectrum would be too large to allocate sensibly.
    #[error("the spectrum [{doppler}, {elevation}, {azimuth}, {range}] exceeds {max} elements")]
    TooLarge {
        /// Doppler bins.
        doppler: usize,
        /// Elevation bins.
        elevation: usize,
        /// Azimuth bins.
        azimuth: usize,
        /// Range bins.
        range: usize,
        /// The limit.
        max: usize,
    },
}
