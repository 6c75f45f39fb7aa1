//! How a node learns that it is to stop: SIGINT or SIGTERM, latched once seen.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Whether SIGINT or SIGTERM was received. iceoryx2's handler reports a signal once, so the
/// answer is latched here for every caller.
pub fn stop_requested() -> bool {
    if !STOP.load(Ordering::Relaxed)
        && iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
    {
        STOP.store(true, Ordering::Relaxed);
    }
    STOP.load(Ordering::Relaxed)
}

/// Remember a stop that iceoryx2 reported through a wait instead of the signal handler.
pub(crate) fn latch_stop() {
    STOP.store(true, Ordering::Relaxed);
}
