//! `gradeflow-cfar-depth`: the classical depth baseline (see the library's `node` module).

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_cfar_depth::contract(), gradeflow_cfar_depth::run)
}
