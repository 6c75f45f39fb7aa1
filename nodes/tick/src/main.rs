//! `gradeflow-tick`: see the library.

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_tick::contract(), gradeflow_tick::run)
}
