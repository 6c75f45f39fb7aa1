//! `gradeflow-radar-depth`: GRADE Stage 1 (see the library).

fn main() -> std::process::ExitCode {
    gradeflow_core::entry::run_node_validated(
        gradeflow_radar_depth::contract(),
        gradeflow_radar_depth::validate,
        gradeflow_radar_depth::run,
    )
}
