//! `gradeflow-camera`: the camera source (see the library's `node` module).

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_camera::contract(), gradeflow_camera::run)
}
