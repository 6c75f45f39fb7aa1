//! `gradeflow-dataset`: replays a `gradeflow simulate` split as a graph source (see the
//! library's `node` module).

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_dataset::contract(), gradeflow_dataset::run)
}
