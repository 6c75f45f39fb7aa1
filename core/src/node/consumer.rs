//! The consumer half of the shared-memory handshake: one iceoryx2 subscriber per connected
//! input, a WaitSet to sleep on, answering a new producer's hello once this side of the
//! connection is open, and acknowledging its end-of-stream.

use super::stop::latch_stop;
use crate::error::{Context, Error, ErrorKind, Result};
use crate::graph::{Graph, InputTable, Overflow, WakeMode};
use crate::tensor::TensorHeader;
use crate::transport::{self, ConsumerPort, EdgeConfig, Ipc, TensorSubscriber};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::waitset::WaitSetRunResult;
use std::time::{Duration, Instant};

/// One connected input as this node opens it: its name, its settings and its producer.
pub(super) struct Edge<'g> {
    pub(super) name: &'g str,
    pub(super) table: &'g InputTable,
    pub(super) producer: &'g str,
    pub(super) output: &'g str,
}

struct Subscription {
    /// The input's name, for log lines.
    name: String,
    subscriber: TensorSubscriber,
    /// How this input answers its producer (hello, end-of-stream), and its consumer index.
    ack: Option<(Notifier<Ipc>, usize)>,
}

struct WaitOwner {
    waitset: WaitSet<Ipc>,
    listeners: Vec<Listener<Ipc>>,
}

type Guards<'a> = Vec<WaitSetGuard<'a, 'a, Ipc>>;

self_cell::self_cell!(
    struct Waiter {
        owner: WaitOwner,
        #[not_covariant]
        dependent: Guards,
    }
);

/// A node's inputs in shared memory, in the order of its input ports.
pub(super) struct SharedInputs {
    subscriptions: Vec<Subscription>,
    waiter: Waiter,
    wake: WakeMode,
    /// Look for data this often instead of being woken by producers.
    pub(super) poll: Option<Duration>,
}

impl SharedInputs {
    pub(super) fn open(
        iox: &iceoryx2::node::Node<Ipc>,
        graph: &Graph,
        node_id: &str,
        edges: &[Edge],
        wake: WakeMode,
    ) -> Result<SharedInputs> {
        let mut subscriptions = vec![];
        let mut listeners = vec![];
        for edge in edges {
            let config = EdgeConfig::for_output(graph, edge.producer, edge.output)?;
            let index = graph
                .consumers(edge.producer, edge.output)
                .iter()
                .position(|c| c.node.id.as_str() == node_id && c.input == edge.name);
            let ConsumerPort {
                subscriber,
                listener,
                ack,
                ..
            } = ConsumerPort::open(
                iox,
                config,
                edge.table.queue,
                index,
                edge.table.overflow == Overflow::Block,
            )?;
            listeners.push(listener);
            subscriptions.push(Subscription {
                name: edge.name.to_string(),
                subscriber,
                ack,
            });
        }
        let waiter = Waiter::try_new(
            WaitOwner {
                waitset: WaitSetBuilder::new()
                    .create::<Ipc>()
                    .context(ErrorKind::Transport, "cannot create WaitSet")?,
                listeners,
            },
            |owner| {
                owner
                    .listeners
                    .iter()
                    .map(|l| owner.waitset.attach_notification(l))
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .context(ErrorKind::Transport, "cannot attach listener to WaitSet")
            },
        )?;
        Ok(SharedInputs {
            subscriptions,
            waiter,
            wake,
            poll: None,
        })
    }

    /// The next sample input `port` holds, if any.
    pub(super) fn receive(&self, port: usize) -> Result<Option<Sample<Ipc, [u8], TensorHeader>>> {
        let s = &self.subscriptions[port];
        match s.subscriber.receive() {
            // The queue holds samples, but the node still holds every one it may borrow:
            // its own code keeps tensors beyond their frame, which no restart mends.
            Err(iceoryx2::port::ReceiveError::ExceedsMaxBorrows) => Err(Error::new(
                ErrorKind::Node,
                format!(
                    "input {:?}: the node holds every sample it may borrow, so it keeps \
                     received tensors beyond their frame; copy what it keeps (in Python: \
                     s[{:?}].copy())",
                    s.name, s.name
                ),
            )),
            received => received.with_context(ErrorKind::Transport, || {
                format!("input {:?}: receive failed", s.name)
            }),
        }
    }

    /// Tell input `port`'s producer that its end-of-stream arrived.
    pub(super) fn acknowledge_end(&self, port: usize) {
        let s = &self.subscriptions[port];
        if let Some((notifier, index)) = &s.ack
            && let Err(e) = notifier.notify_with_custom_event_id(transport::ack_event(*index))
        {
            tracing::warn!(
                "input {:?}: cannot acknowledge end-of-stream: {e:?}",
                s.name
            );
        }
    }

    /// Sleep until a producer sends, at most `timeout`, answering hellos meanwhile.
    pub(super) fn wait(&mut self, timeout: Duration) -> Result<()> {
        if let Some(period) = self.poll {
            std::thread::sleep(timeout.min(period));
            // Drains the events producers sent meanwhile, and answers their hellos.
            self.answer_hellos();
            return Ok(());
        }
        if self.wake == WakeMode::Spin {
            let until = Instant::now() + timeout;
            let mut last_poll = Instant::now();
            while Instant::now() < until {
                if self
                    .subscriptions
                    .iter()
                    .any(|s| s.subscriber.has_samples().unwrap_or(true))
                {
                    return Ok(());
                }
                // Producers' hellos are events; a spinning node looks at them every millisecond.
                if last_poll.elapsed() > Duration::from_millis(1) {
                    last_poll = Instant::now();
                    self.answer_hellos();
                }
                std::hint::spin_loop();
            }
            return Ok(());
        }
        let result = self.waiter.with_dependent(|owner, _guards| {
            owner
                .waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
        });
        self.answer_hellos();
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => latch_stop(),
            Ok(_) => {}
            Err(e) => return Err(e).context(ErrorKind::Transport, "WaitSet wait failed"),
        }
        Ok(())
    }

    /// Drain the inputs' events; for a producer's hello, open this side of the connection
    /// to it and answer that we are connected.
    fn answer_hellos(&mut self) {
        let owner = self.waiter.borrow_owner();
        for (s, listener) in self.subscriptions.iter().zip(&owner.listeners) {
            let mut hello = false;
            let _ = listener.try_wait(|e| hello |= e.id == transport::HELLO_EVENT);
            if !hello {
                continue;
            }
            if let Err(e) = s.subscriber.update_connections() {
                tracing::warn!("input {:?}: cannot connect to the producer: {e:?}", s.name);
                continue;
            }
            if let Some((notifier, index)) = &s.ack
                && let Err(e) =
                    notifier.notify_with_custom_event_id(transport::connected_event(*index))
            {
                tracing::warn!("input {:?}: cannot answer the producer: {e:?}", s.name);
            }
        }
    }
}
