//! The radar front end: FMCW configuration, the IWR1843 virtual array, the simulator, the
//! DCA1000 capture and recorded sessions, behind the `gradeflow-radar` node.
//!
//! The node is [`contract`] and [`run`] (the `node` module), which `main` runs and
//! `tests/in_process.rs` runs in the test process.

#![warn(missing_docs)]

pub mod building_radar;
pub mod cli;
pub mod clutter;
pub mod config;
pub mod dca1000;
pub mod ghosts;
pub mod lanes;
mod node;
pub mod recording;
pub mod sim;
pub mod variation;

pub use building_radar::BuildingRadar;
pub use config::FmcwConfig;
pub use lanes::LaneOrder;
pub use node::{RadarParams, contract, run};
