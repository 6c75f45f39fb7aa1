//! `gradeflow-rgb-guidance`: GRADE's visual branch (see the library's `guidance` module).

use gradeflow_rgb_guidance::guidance;

fn main() -> std::process::ExitCode {
    gradeflow_core::entry::run_node_validated(
        guidance::contract(),
        guidance::validate,
        guidance::run,
    )
}
