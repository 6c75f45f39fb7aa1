//! `gradeflow-fft`: raw AWR1843Boost frames (complex `[chirps, 3, 4, samples]`) to the
//! magnitude-and-phase spectrum `[doppler, elevation, azimuth, range, 2]` (f32) that GRT and
//! GRADE take as input, with xwr's numerics (see the `gradeflow_fft` library and its
//! `node` module).

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_fft::contract(), gradeflow_fft::run)
}
