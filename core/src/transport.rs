//! The iceoryx2 data plane: one publish-subscribe service per node output, paired with an
//! event service so consumers can sleep on a WaitSet. Producer and consumers derive every
//! service setting from the same graph file, because iceoryx2 refuses to open a service
//! whose settings differ from its creator's.

use crate::error::{Context, Error, ErrorKind, Result};
use crate::graph::{Graph, Overflow};
use crate::tensor::{PAYLOAD_ALIGN, TensorHeader};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// The iceoryx2 service flavour of every gradeflow port: inter-process, over shared memory.
pub type Ipc = ipc::Service;
/// Publisher of a tensor output: a byte-slice payload with a [`TensorHeader`] user header.
pub type TensorPublisher = Publisher<Ipc, [u8], TensorHeader>;
/// Subscriber of a tensor output, the consumer half of [`TensorPublisher`].
pub type TensorSubscriber = Subscriber<Ipc, [u8], TensorHeader>;

/// Subscribers an output admits beyond its graph consumers: monitors, bridges, benchmarks.
pub const SPARE_SUBSCRIBERS: usize = 2;
/// A restarted producer may open its port before the dead one is cleaned up.
const MAX_PUBLISHERS: usize = 2;
/// Initial segment for outputs with a symbolic shape and no `max_bytes`; it grows by powers of two.
const DYNAMIC_INITIAL_BYTES: usize = 4096;

/// The service of output `output` of `node`: `gradeflow/<graph>/<node>/<output>`, where `graph`
/// is the graph's shared-memory namespace ([`Graph::shm_namespace`]).
pub fn data_service_name(graph: &str, node: &str, output: &str) -> String {
    format!("gradeflow/{graph}/{node}/{output}")
}

/// The service a node publishes its [`NodeStats`](crate::stats::NodeStats) on:
/// `gradeflow/<graph>/@stats/<node>`.
pub fn stats_service_name(graph: &str, node: &str) -> String {
    format!("gradeflow/{graph}/@stats/{node}")
}

/// The iceoryx2 node name the process of graph node `node` runs as:
/// `gradeflow/<graph>/<node>`.
pub fn iox_node_name(graph: &str, node: &str) -> String {
    format!("gradeflow/{graph}/{node}")
}

fn service_name(s: &str) -> Result<ServiceName> {
    ServiceName::new(s).with_context(ErrorKind::Transport, || {
        format!("invalid service name {s:?}")
    })
}

/// An iceoryx2 node named `name`, which every port of this process is opened through.
pub fn create_iox_node(name: &str) -> Result<iceoryx2::node::Node<Ipc>> {
    let node_name = NodeName::new(name).with_context(ErrorKind::Transport, || {
        format!("invalid node name {name:?}")
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .create::<Ipc>()
        .context(ErrorKind::Transport, "cannot create iceoryx2 node")
}

/// Settings of one output's services, derived from the graph.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdgeConfig {
    /// Name of the output's data and event services ([`data_service_name`]).
    pub service: String,
    /// Subscribers the service admits: the graph consumers plus [`SPARE_SUBSCRIBERS`].
    pub max_subscribers: usize,
    /// Queue capacity of each subscriber: the largest `queue` of the output's consumers, at
    /// least 1.
    pub buffer: usize,
    /// Samples a subscriber may hold at once: `buffer`, plus 2 that alignment keeps while it
    /// waits for partner frames.
    pub borrowed: usize,
    /// Latest-only ring (true) or lossless back-pressure (false).
    pub safe_overflow: bool,
    /// iceoryx2 nodes that may open the services: consumers, spares, publishers and 2 more.
    pub max_nodes: usize,
    /// Bytes per sample the segment is sized for.
    pub max_bytes: usize,
    /// Whether the segment may grow (symbolic shapes without `max_bytes`).
    pub growable: bool,
    /// Graph consumers the producer waits for before its first frame.
    pub consumers: usize,
}

impl EdgeConfig {
    /// iceoryx2 applies overflow per service, so one lossless consumer makes the whole
    /// output lossless; the producer then skips (never waits for) a latest-only consumer
    /// whose queue is full, and that consumer counts the gap.
    pub fn for_output(graph: &Graph, node: &str, output: &str) -> Result<EdgeConfig> {
        let spec = graph
            .output(node, output)
            .ok_or_else(|| Error::Port(format!("node {node:?} has no output {output:?}")))?;
        let consumers = graph.consumers(node, output);
        if consumers.len() > MAX_CONSUMERS {
            return Err(Error::Port(format!(
                "output {node}/{output} has {} consumers; at most {MAX_CONSUMERS} are supported",
                consumers.len()
            )));
        }
        let lossless = consumers
            .iter()
            .filter(|c| c.spec.overflow == Overflow::Block)
            .count();
        let buffer = consumers
            .iter()
            .map(|c| c.spec.queue)
            .max()
            .unwrap_or(1)
            .max(1);
        let fixed = spec
            .fixed_bytes()
            .map_err(|e| Error::Port(format!("output {node}/{output}: {e}")))?;
        let (max_bytes, growable) = match (fixed, spec.max_bytes) {
            (Some(b), _) => (b, false),
            (None, Some(m)) => (m, false),
            (None, None) => (DYNAMIC_INITIAL_BYTES, true),
        };
        Ok(EdgeConfig {
            service: data_service_name(&graph.shm_namespace(), node, output),
            max_subscribers: consumers.len() + SPARE_SUBSCRIBERS,
            buffer,
            // Alignment holds samples while waiting for partner frames.
            borrowed: buffer + 2,
            safe_overflow: lossless == 0,
            max_nodes: consumers.len() + SPARE_SUBSCRIBERS + MAX_PUBLISHERS + 2,
            max_bytes: max_bytes.max(1),
            growable,
            consumers: consumers.len(),
        })
    }

    fn open_data(
        &self,
        node: &iceoryx2::node::Node<Ipc>,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], TensorHeader>,
    > {
        let align = Alignment::new(PAYLOAD_ALIGN).expect("power of two");
        node.service_builder(&service_name(&self.service)?)
            .publish_subscribe::<[u8]>()
            .user_header::<TensorHeader>()
            .payload_alignment(align)
            .enable_safe_overflow(self.safe_overflow)
            .subscriber_max_buffer_size(self.buffer)
            .subscriber_max_borrowed_samples(self.borrowed)
            .history_size(0)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(self.max_subscribers)
            .max_nodes(self.max_nodes)
            .open_or_create()
            .with_context(ErrorKind::Transport, || {
                format!("cannot open service {:?}", self.service)
            })
    }

    /// The output's event service: the producer notifies new data; each graph consumer
    /// notifies its end-of-stream acknowledgement (event id 1 + its index) back.
    fn open_event(
        &self,
        node: &iceoryx2::node::Node<Ipc>,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>> {
        node.service_builder(&service_name(&self.service)?)
            .event()
            .max_listeners(self.max_subscribers + MAX_PUBLISHERS)
            .max_notifiers(MAX_PUBLISHERS + self.max_subscribers)
            .max_nodes(self.max_nodes)
            .open_or_create()
            .with_context(ErrorKind::Transport, || {
                format!("cannot open event service {:?}", self.service)
            })
    }
}

/// Event ids on an output's event service. 0 announces data. A new producer repeats
/// `HELLO_EVENT` until every graph consumer has answered `connected_event(i)`: iceoryx2
/// silently drops samples for a subscriber whose side of the connection is not open yet
/// once its queue is full, so frames must not flow before. Consumers acknowledge
/// end-of-stream with `ack_event(i)`.
pub const HELLO_EVENT: EventId = EventId::new(255);
/// Graph consumers one output may have (event ids 1–127 and 128–254).
pub const MAX_CONSUMERS: usize = 127;

/// The event id with which graph consumer `consumer_index` acknowledges end-of-stream.
pub fn ack_event(consumer_index: usize) -> EventId {
    EventId::new(1 + consumer_index)
}

/// The event id with which graph consumer `consumer_index` answers a producer's [`HELLO_EVENT`].
pub fn connected_event(consumer_index: usize) -> EventId {
    EventId::new(1 + MAX_CONSUMERS + consumer_index)
}

/// Subscriber names that say whether the producer may wait for a full queue: iceoryx2
/// applies back-pressure per service, so the producer asks each full subscriber's name.
const LOSSLESS_SUBSCRIBER: &str = "lossless";
const LATEST_SUBSCRIBER: &str = "latest";

/// Producer side of an output.
pub struct ProducerPort {
    /// The settings the port was opened with.
    pub config: EdgeConfig,
    /// The publish-subscribe service, kept to list its subscribers.
    pub service:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], TensorHeader>,
    /// Publishes the output's samples, loaned and written in place.
    pub publisher: TensorPublisher,
    /// Announces new data (event 0) and [`HELLO_EVENT`] on the output's event service.
    pub notifier: Notifier<Ipc>,
    /// Receives the consumers' end-of-stream acknowledgements.
    pub acks: Listener<Ipc>,
    /// Subscribers the producer never waits for (latest-only consumers, taps).
    latest_subscribers: Arc<Mutex<HashSet<u128>>>,
    /// Set for end-of-stream, which every consumer must receive.
    wait_for_all: Arc<AtomicBool>,
}

impl ProducerPort {
    /// `on_backpressure` is called while a lossless consumer's queue is full; returning
    /// `false` gives up delivering that sample to it. A latest-only consumer or tap with a
    /// full queue is never waited for: it misses the sample and counts the gap.
    pub fn open(
        node: &iceoryx2::node::Node<Ipc>,
        config: EdgeConfig,
        on_backpressure: impl Fn() -> bool + Send + 'static,
    ) -> Result<ProducerPort> {
        use iceoryx2::port::BackpressureAction;
        let service = config.open_data(node)?;
        let event = config.open_event(node)?;
        let strategy = if config.growable {
            AllocationStrategy::PowerOfTwo
        } else {
            AllocationStrategy::Static
        };
        let latest_subscribers: Arc<Mutex<HashSet<u128>>> = Arc::default();
        let wait_for_all = Arc::new(AtomicBool::new(false));
        let (latest, all) = (latest_subscribers.clone(), wait_for_all.clone());
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(config.max_bytes)
            .allocation_strategy(strategy)
            .max_loaned_samples(2)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                let never_wait = !all.load(Ordering::Relaxed)
                    && latest
                        .lock()
                        .is_ok_and(|l| l.contains(&info.receiver_port_id));
                if !never_wait && on_backpressure() {
                    BackpressureAction::Retry
                } else {
                    BackpressureAction::DiscardData
                }
            })
            .create()
            .with_context(ErrorKind::Transport, || {
                format!("cannot create publisher on {:?}", config.service)
            })?;
        let notifier = event
            .notifier_builder()
            .create()
            .with_context(ErrorKind::Transport, || {
                format!("cannot create notifier on {:?}", config.service)
            })?;
        let acks = event
            .listener_builder()
            .create()
            .with_context(ErrorKind::Transport, || {
                format!("cannot create listener on {:?}", config.service)
            })?;
        Ok(ProducerPort {
            config,
            service,
            publisher,
            notifier,
            acks,
            latest_subscribers,
            wait_for_all,
        })
    }

    /// From now on wait for every consumer, latest-only ones included (end-of-stream).
    pub fn deliver_to_all(&self) {
        self.wait_for_all.store(true, Ordering::Relaxed);
    }

    /// Learn which subscribers are latest-only (they may have come or gone since the last
    /// send): a scan of the service's few subscriber slots in shared memory.
    pub fn refresh_subscribers(&self) {
        let Ok(mut latest) = self.latest_subscribers.lock() else {
            return;
        };
        latest.clear();
        self.service.dynamic_config().list_subscribers(|s| {
            if s.subscriber_name.as_str() != LOSSLESS_SUBSCRIBER {
                latest.insert(s.subscriber_id.value());
            }
            CallbackProgression::Continue
        });
    }
}

/// Consumer side of an edge.
pub struct ConsumerPort {
    /// The settings the port was opened with.
    pub config: EdgeConfig,
    /// Receives the producer's samples.
    pub subscriber: TensorSubscriber,
    /// Wakes the consumer on the producer's events (data, hello).
    pub listener: Listener<Ipc>,
    /// For graph consumers: a notifier to answer the producer, and this consumer's index.
    pub ack: Option<(Notifier<Ipc>, usize)>,
}

impl ConsumerPort {
    /// `consumer_index` is this input's place among the output's graph consumers (`None`
    /// for taps such as monitors, which the producer does not wait for). Only a `lossless`
    /// subscriber holds the producer back when its queue is full.
    pub fn open(
        node: &iceoryx2::node::Node<Ipc>,
        config: EdgeConfig,
        queue: usize,
        consumer_index: Option<usize>,
        lossless: bool,
    ) -> Result<ConsumerPort> {
        let service = config.open_data(node)?;
        let event = config.open_event(node)?;
        let name = if lossless && consumer_index.is_some() {
            LOSSLESS_SUBSCRIBER
        } else {
            LATEST_SUBSCRIBER
        };
        let name = PortName::new(name).expect("valid port name");
        let subscriber = service
            .subscriber_builder()
            .name(&name)
            .buffer_size(queue.clamp(1, config.buffer))
            .create()
            .with_context(ErrorKind::Transport, || {
                format!("cannot create subscriber on {:?}", config.service)
            })?;
        let listener = event
            .listener_builder()
            .create()
            .with_context(ErrorKind::Transport, || {
                format!("cannot create listener on {:?}", config.service)
            })?;
        let ack = match consumer_index {
            Some(i) => {
                let notifier = event
                    .notifier_builder()
                    .create()
                    .with_context(ErrorKind::Transport, || {
                        format!("cannot create notifier on {:?}", config.service)
                    })?;
                Some((notifier, i))
            }
            None => None,
        };
        Ok(ConsumerPort {
            config,
            subscriber,
            listener,
            ack,
        })
    }
}

/// Remove the shared-memory resources of dead iceoryx2 nodes; returns how many were cleaned.
pub fn cleanup_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = iceoryx2::node::Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Quiet iceoryx2's own logger (it warns about a missing config file on every start).
pub fn quiet_iceoryx2() {
    iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error);
}

/// The per-node statistics service: history 1, so a late subscriber sees the latest record.
pub fn open_stats_service(
    node: &iceoryx2::node::Node<Ipc>,
    graph: &str,
    node_id: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        Ipc,
        crate::stats::NodeStats,
        (),
    >,
> {
    let name = stats_service_name(graph, node_id);
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<crate::stats::NodeStats>()
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(true)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(4)
        .max_nodes(8)
        .open_or_create()
        .with_context(ErrorKind::Transport, || {
            format!("cannot open stats service {name:?}")
        })
}
