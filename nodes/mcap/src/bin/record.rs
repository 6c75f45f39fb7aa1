//! `gradeflow-record`: see the library's `record` module.

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(
        gradeflow_mcap::record::contract(),
        gradeflow_mcap::record::run,
    )
}
