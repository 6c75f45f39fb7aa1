//! The producer half of the shared-memory handshake: an output's iceoryx2 publisher, the
//! hello it repeats until every graph consumer has connected, the send of a sample written
//! in place, and the wait for consumers to acknowledge end-of-stream.

use super::accounting::Accounting;
use super::stop::stop_requested;
use crate::counters::OutputCount;
use crate::error::{Context, Error, ErrorKind, Result};
use crate::graph::Graph;
use crate::tensor::TensorHeader;
use crate::transport::{self, EdgeConfig, Ipc, ProducerPort};
use std::cell::Cell;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How often a new producer repeats its hello while consumers connect.
const HELLO_INTERVAL: Duration = Duration::from_millis(5);
/// How long a finished producer waits for its consumers to acknowledge end-of-stream.
const EOS_ACK_TIMEOUT: Duration = Duration::from_secs(3);
/// How long a producer waits for its consumers before the first frame.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// A loaned sample of an output, written in place before it is sent.
pub(super) type SharedSample = iceoryx2::sample_mut::SampleMut<Ipc, [u8], TensorHeader>;

/// One output in shared memory.
pub(super) struct SharedOutput {
    port: ProducerPort,
    /// Every graph consumer has answered the hello (or the wait gave up).
    connected: Cell<bool>,
}

impl SharedOutput {
    /// Open output `name` of `node`; `counter` is its block in this node's counters (none
    /// for a remote node's output that a link republishes).
    pub(super) fn open(
        iox: &iceoryx2::node::Node<Ipc>,
        graph: &Graph,
        node: &str,
        name: &str,
        counter: Option<usize>,
        accounting: &Accounting,
    ) -> Result<SharedOutput> {
        let config = EdgeConfig::for_output(graph, node, name)?;
        let drops = accounting.backpressure_drops.clone();
        let counters = accounting.counters.clone();
        let port = ProducerPort::open(iox, config, move || {
            if stop_requested() {
                drops.fetch_add(1, Ordering::Relaxed);
                if let Some(c) = counter {
                    counters.add_output(c, OutputCount::Backpressure, 1);
                }
                return false;
            }
            // Blocked on a full lossless consumer: yield the core instead of spinning.
            std::thread::sleep(Duration::from_micros(20));
            true
        })?;
        Ok(SharedOutput {
            port,
            connected: Cell::new(false),
        })
    }

    /// Loan a sample of at least `bytes` (never empty), to be written in place and sent.
    /// It holds stale bytes of earlier frames.
    pub(super) fn loan(&self, name: &str, bytes: usize) -> Result<SharedSample> {
        self.port.refresh_subscribers();
        let sample = self
            .port
            .publisher
            .loan_slice_uninit(bytes.max(1))
            .with_context(ErrorKind::Transport, || {
                format!("output {name:?}: cannot loan {bytes} bytes")
            })?;
        // SAFETY: u8 has no invalid bit patterns and the segment is mapped memory; whoever
        // fills the sample overwrites the payload before it is sent.
        Ok(unsafe { sample.assume_init() })
    }

    /// Send a loaned `sample` under the header `stamp` gives, and wake its consumers.
    pub(super) fn send(
        &self,
        name: &str,
        mut sample: SharedSample,
        stamp: impl FnOnce() -> TensorHeader,
    ) -> Result<()> {
        *sample.user_header_mut() = stamp();
        sample.send().with_context(ErrorKind::Transport, || {
            format!("output {name:?}: send failed")
        })?;
        self.port
            .notifier
            .notify()
            .with_context(ErrorKind::Transport, || {
                format!("output {name:?}: notify failed")
            })?;
        Ok(())
    }

    /// Send end-of-stream (to every consumer, latest-only ones included) and stay until
    /// the graph consumers have acknowledged it.
    pub(super) fn finish(&self, name: &str, stamp: impl FnOnce() -> TensorHeader) -> Result<()> {
        self.port.deliver_to_all();
        let sample = self.loan(name, 0)?;
        self.send(name, sample, stamp)?;
        self.wait_for_acks(name);
        Ok(())
    }

    /// Stay until every graph consumer has acknowledged end-of-stream: iceoryx2 discards
    /// a departed publisher's samples that a subscriber has not connected to yet, so a
    /// producer that exits at once can lose its last frames. Not when stopping: then the
    /// consumers are going away too.
    fn wait_for_acks(&self, name: &str) {
        let want = self.port.config.consumers;
        let mut seen = vec![false; want];
        let deadline = Instant::now() + EOS_ACK_TIMEOUT;
        while seen.iter().any(|s| !s) && !stop_requested() {
            let _ = self.port.acks.try_wait(|event| {
                if let Some(i) = event.id.as_value().checked_sub(1)
                    && i < want
                {
                    seen[i] = true;
                }
            });
            if Instant::now() > deadline {
                tracing::warn!(
                    "output {name:?}: {} of {want} consumers acknowledged end-of-stream within {EOS_ACK_TIMEOUT:?}",
                    seen.iter().filter(|s| **s).count()
                );
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// No edge may lose its first frames to a consumer that is still starting: frames sent
    /// before a consumer connects would be lost without being counted anywhere.
    pub(super) fn wait_for_consumers(&self, name: &str, accounting: &Accounting) -> Result<()> {
        if self.connected.get() {
            return Ok(());
        }
        let want = self.port.config.consumers;
        let mut seen = vec![false; want];
        let deadline = Instant::now() + CONNECT_TIMEOUT;
        let mut last_hello: Option<Instant> = None;
        while seen.iter().any(|s| !s) {
            if stop_requested() {
                return Err(Error::new(
                    ErrorKind::Transport,
                    "stopped while waiting for consumers",
                ));
            }
            if Instant::now() > deadline {
                tracing::warn!(
                    "output {name:?}: {} of {want} consumers connected after {CONNECT_TIMEOUT:?}; sending anyway",
                    seen.iter().filter(|s| **s).count()
                );
                break;
            }
            if last_hello.is_none_or(|t| t.elapsed() > HELLO_INTERVAL) {
                last_hello = Some(Instant::now());
                self.port
                    .notifier
                    .notify_with_custom_event_id(transport::HELLO_EVENT)
                    .with_context(ErrorKind::Transport, || {
                        format!("output {name:?}: notify failed")
                    })?;
            }
            let _ = self.port.acks.try_wait(|event| {
                let first = transport::connected_event(0).as_value();
                if let Some(i) = event.id.as_value().checked_sub(first)
                    && i < want
                {
                    seen[i] = true;
                }
            });
            accounting.maybe_publish();
            std::thread::sleep(Duration::from_millis(1));
        }
        self.connected.set(true);
        Ok(())
    }
}
