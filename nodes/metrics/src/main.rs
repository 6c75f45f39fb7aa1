//! `gradeflow-metrics`: scores every connected depth prediction against the camera's ground
//! truth (see the library's `node` module).

fn main() -> std::process::ExitCode {
    gradeflow_core::entry::run_node_validated(
        gradeflow_metrics::node::contract(),
        gradeflow_metrics::node::validate,
        gradeflow_metrics::node::run,
    )
}
