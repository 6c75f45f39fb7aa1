//! `gradeflow-bridge`: republishes graph outputs over Zenoh (see the library's `export`
//! module).

use gradeflow_bridge::export;

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(export::contract(), export::run)
}
