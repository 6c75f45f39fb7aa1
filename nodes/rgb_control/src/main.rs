//! `gradeflow-rgb-control`: replaces the camera image with a control image (see the library).

fn main() -> std::process::ExitCode {
    gradeflow_core::entry::run_node_validated(
        gradeflow_rgb_control::contract(),
        gradeflow_rgb_control::validate,
        gradeflow_rgb_control::run,
    )
}
