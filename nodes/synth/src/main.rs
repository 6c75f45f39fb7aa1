//! `gradeflow-synth`: see the library.

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_synth::contract(), gradeflow_synth::run)
}
