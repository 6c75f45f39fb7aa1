//! `gradeflow-rgb-depth`: the RGB-only depth baseline (see the library's `depth` module).

use gradeflow_rgb_guidance::depth;

fn main() -> std::process::ExitCode {
    gradeflow_core::entry::run_node_validated(depth::contract(), depth::validate, depth::run)
}
