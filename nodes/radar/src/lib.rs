//! The radar front end: FMCW configuration, the IWR1843 virtual array, and the simulator
//! behind the `gradeflow-radar` node's `sim` mode.

pub mod cli;
pub mod config;
pub mod dca1000;
pub mod lanes;
pub mod recording;
pub mod sim;

pub use config::FmcwConfig;
pub use lanes::LaneOrder;
