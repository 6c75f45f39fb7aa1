//! What a run of a graph leaves on the host: the nodes' counters files and the
//! supervisor's iceoryx2 node, by which a second supervisor of the same graph is refused.

use crate::error::{Error, Result};
use crate::transport::Ipc;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};

/// Where the nodes' counters live: shared memory where the system has it.
fn counters_dir() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        shm.to_path_buf()
    } else {
        std::env::temp_dir()
    }
}

/// The counters file of `node` in a run of the graph whose shared memory is `namespace`.
pub fn counters_path(namespace: &str, node: &str) -> PathBuf {
    counters_dir().join(format!("gradeflow.{namespace}.{node}.counters"))
}

/// Counters files a supervisor of this graph left when it was killed; none can be in use,
/// since a second supervisor of a running graph is refused.
pub(super) fn remove_stale_counters(namespace: &str) -> usize {
    let prefix = format!("gradeflow.{namespace}.");
    let Ok(entries) = std::fs::read_dir(counters_dir()) else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(&prefix) && name.ends_with(".counters")
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

pub(super) fn supervisor_node_name(graph: &str) -> String {
    format!("gradeflow/{graph}/@supervisor")
}

/// Refuse to start a second instance of a graph on this host: their services would mix.
pub(super) fn ensure_not_running(graph: &str) -> Result<()> {
    let name = supervisor_node_name(graph);
    let mut running = false;
    let _ = iceoryx2::node::Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Alive(view) = &state
            && view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
        {
            running = true;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    if running {
        return Err(Error::configuration(format!(
            "graph {graph:?} is already running on this host (stop its supervisor first)"
        )));
    }
    Ok(())
}
