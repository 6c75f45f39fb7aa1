//! `gradeflow-diffusion`: refines the radar depth with the radar-conditioned latent diffusion
//! of GRADE Stage 2, optionally guided by the RGB branch's residuals (see the library's
//! `node` module).

fn main() -> std::process::ExitCode {
    gradeflow_core::entry::run_node_validated(
        gradeflow_diffusion::contract(),
        gradeflow_diffusion::validate,
        gradeflow_diffusion::run,
    )
}
