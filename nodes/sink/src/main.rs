//! `gradeflow-sink`: see the library.

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_sink::contract(), gradeflow_sink::run)
}
