//! `gradeflow-replay`: see the library's `replay` module.

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(
        gradeflow_mcap::replay::contract(),
        gradeflow_mcap::replay::run,
    )
}
