//! `gradeflow-foxglove`: a Foxglove WebSocket server node (see the library).

fn main() -> std::process::ExitCode {
    gradeflow_core::node::run_node(gradeflow_foxglove::contract(), gradeflow_foxglove::run)
}
