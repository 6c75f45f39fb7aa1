//! `gradeflow-radar`: the radar source (see the library's `node` module).

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_radar::contract(), gradeflow_radar::run)
}
