//! `gradeflow-passthrough`: see the library.

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(
        gradeflow_passthrough::contract(),
        gradeflow_passthrough::run,
    )
}
