//! `gradeflow-bridge-import`: the receiving end of a multi-host link (see the library's
//! `import` module).

use gradeflow_bridge::import;

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(import::contract(), import::run)
}
