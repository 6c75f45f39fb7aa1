//! `gradeflow-refiner`: the Stage-1 + CNN-refiner baseline (see the library).

fn main() -> std::process::ExitCode {
    gradeflow_core::entry::run_node_validated(
        gradeflow_refiner::contract(),
        gradeflow_refiner::validate,
        gradeflow_refiner::run,
    )
}
