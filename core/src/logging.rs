//! Logging for nodes and tools: `tracing` to stderr, filtered by `RUST_LOG` (default `info`,
//! with Zenoh's own per-session chatter at `warn`).
//! Under the supervisor, which prefixes each line with the node id and a time, nodes print
//! neither.

use tracing_subscriber::EnvFilter;

/// Install the subscriber for this process; a second call (a subscriber already set) does nothing.
pub fn init() {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,zenoh=warn"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false);
    let supervised = std::env::var_os(crate::node::env::SUPERVISED).is_some();
    let _ = if supervised {
        builder.without_time().with_ansi(false).try_init()
    } else {
        builder.try_init()
    };
}
