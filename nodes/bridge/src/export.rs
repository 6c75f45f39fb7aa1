//! The `gradeflow-bridge` node: republishes graph outputs over Zenoh under
//! `gradeflow/<graph>/<node>/<output>` (see [`keys`](crate::keys)) as raw tensors, ROS 2
//! images, PNG previews and JSON; answers `…/latest` and `gradeflow/<graph>/@status`
//! queries; declares a liveliness token per running node. It is one more iceoryx2
//! subscriber: it encodes a format only while a remote subscriber matches it.
//!
//! With `link = true` it is the sending end of a multi-host graph (the supervisor adds it as
//! `@export`): raw tensors only, lossless (Zenoh back-pressure reaches the local producer),
//! and it waits for each importing host before forwarding the first frame.
//!
//! The node is its [`contract`] and its body [`run`]: a [`Bridge`] opened on the graph's
//! ports, serving the inputs until they end, then closed.

use crate::encode::{self, Format};
use crate::keys;
use crate::session::{DEFAULT_ENDPOINT, ZenohOptions};
use crate::status::StatusBoard;
use gradeflow_core::graph::{OutputSpec, split_port};
use gradeflow_core::prelude::*;
use gradeflow_core::wire;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

/// The node's params.
#[derive(Params)]
pub struct BridgeParams {
    /// Zenoh endpoints to listen on (loopback by default)
    #[param(default = vec![DEFAULT_ENDPOINT])]
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (a router, another host)
    #[param(default)]
    pub connect: Vec<String>,
    /// Zenoh json5 config file (TLS, authentication, access control), relative to the graph
    #[param(path, need_not_exist)]
    pub zenoh_config: Option<PathBuf>,
    /// formats per port, e.g. { "diffusion/depth" = ["raw", "image", "preview"] }; others by
    /// dtype and shape
    #[param(default)]
    pub formats: BTreeMap<String, Vec<String>>,
    /// rate limits per format (raw, image, preview, json) or per key suffix
    /// ("diffusion/depth/preview")
    #[param(default = BTreeMap::from([("preview".into(), 2.0)]))]
    pub max_hz: BTreeMap<String, f64>,
    /// far end of the depth preview colour map
    #[param(above = 0.0, default = 11.18)]
    pub max_depth_m: f32,
    /// far end of the preview colour map per float image port in metres, e.g.
    /// { "diffusion/uncertainty" = 0.5 } (small values red; 0 and NaN black, as no depth is);
    /// others use `max_depth_m`
    #[param(default)]
    pub preview_range_m: BTreeMap<String, f32>,
    /// sending end of a multi-host link: raw only, lossless, waits for importers (set by the
    /// supervisor)
    #[param(default = false)]
    pub link: bool,
    /// link: hosts that read each port (set by the supervisor)
    #[param(default)]
    pub importers: BTreeMap<String, Vec<String>>,
}

/// What the node accepts: any inputs, each republished; it publishes nothing locally.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-bridge",
        "republishes its inputs over Zenoh for remote monitors and hosts",
    )
    .any_inputs()
    .params::<BridgeParams>()
}

/// Open the bridge, serve every input until all have ended, and close it.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let mut bridge = Bridge::open(ctx)?;
    bridge.serve(ctx)?;
    bridge.close();
    Ok(())
}

/// How often a monitoring bridge looks for new frames.
const MONITOR_POLL: Duration = Duration::from_millis(5);

/// One key this bridge publishes.
struct Channel {
    port: String,
    format: Format,
    key: String,
    publisher: zenoh::pubsub::Publisher<'static>,
    matching: Arc<AtomicBool>,
    min_interval: Duration,
    last_put: Option<Instant>,
    /// The far end of the port's preview colour map (metres).
    preview_range_m: f32,
}

/// The latest frame of each port, for `…/latest` queries.
type LatestFrames = Arc<Mutex<HashMap<String, (TensorHeader, Vec<u8>)>>>;

fn param_error(name: &str, message: impl Into<String>) -> Error {
    Error::Param {
        name: name.into(),
        message: message.into(),
    }
}

/// A bridge's Zenoh session with a publisher per key it serves, the `…/latest`
/// queryables, and (when monitoring) the status thread.
pub struct Bridge {
    graph: String,
    link: bool,
    importers: BTreeMap<String, Vec<String>>,
    /// Input name → the port (`node/output`) it reads.
    inputs: BTreeMap<String, String>,
    /// Each port's declared spec.
    ports: BTreeMap<String, OutputSpec>,
    channels: Vec<Channel>,
    latest: LatestFrames,
    queryables: Vec<zenoh::query::Queryable<()>>,
    status_thread: Option<StatusThread>,
    session: zenoh::Session,
}

impl Bridge {
    /// Check the params against the node's inputs, open the Zenoh session, declare a
    /// publisher for every format of every port (raw only for a link) and a `…/latest`
    /// queryable for each, and start answering `@status` unless this is a link.
    pub fn open(ctx: &NodeContext) -> Result<Bridge> {
        let BridgeParams {
            listen,
            connect,
            zenoh_config,
            formats: formats_param,
            max_hz,
            max_depth_m,
            preview_range_m,
            link,
            importers,
        } = ctx.params()?;
        let graph = ctx.graph().name().to_string();

        // input name -> port, and each port's declared spec
        let mut inputs: BTreeMap<String, String> = BTreeMap::new();
        let mut ports: BTreeMap<String, OutputSpec> = BTreeMap::new();
        for (name, input) in &ctx.spec().inputs {
            let Some(from) = input.0.from.as_ref() else {
                continue;
            };
            let p = from.to_string();
            let (n, o) = split_port(&p).expect("checked when the graph was loaded");
            let spec = ctx
                .graph()
                .output(n, o)
                .cloned()
                .ok_or_else(|| Error::Port(format!("{p} is not declared")))?;
            inputs.insert(name.clone(), p.clone());
            ports.insert(p, spec);
        }
        for p in formats_param.keys() {
            if !ports.contains_key(p) {
                return Err(param_error(
                    "formats",
                    format!(
                        "{p:?} is not one of the bridge's inputs ({})",
                        ports.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
        }

        for (p, range) in &preview_range_m {
            if !ports.contains_key(p) {
                return Err(param_error(
                    "preview_range_m",
                    format!(
                        "{p:?} is not one of the bridge's inputs ({})",
                        ports.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
            if !(range.is_finite() && *range > 0.0) {
                return Err(param_error(
                    "preview_range_m",
                    format!("{p}: {range} is not a positive range"),
                ));
            }
        }

        for key in max_hz.keys() {
            let known = ["raw", "image", "preview", "json"].contains(&key.as_str())
                || key
                    .rsplit_once('/')
                    .is_some_and(|(p, f)| ports.contains_key(p) && Format::from_name(f).is_some());
            if !known {
                return Err(param_error(
                    "max_hz",
                    format!(
                        "{key:?} is neither a format (raw, image, preview, json) nor <node>/<output>/<format> of an input"
                    ),
                ));
            }
        }

        let session = ZenohOptions {
            config: zenoh_config,
            listen,
            connect,
        }
        .open()?;
        let mut channels = vec![];
        for (port, spec) in &ports {
            let formats = match formats_param.get(port) {
                _ if link => vec![Format::Raw],
                Some(names) => names
                    .iter()
                    .map(|n| {
                        let f = Format::from_name(n).ok_or_else(|| {
                            param_error(
                                "formats",
                                format!("{port}: unknown format {n:?} (raw, image, preview, json)"),
                            )
                        })?;
                        match f.unsupported(spec) {
                            Some(why) => Err(param_error("formats", format!("{port}: {why}"))),
                            None => Ok(f),
                        }
                    })
                    .collect::<Result<Vec<_>>>()?,
                None => Format::auto(spec),
            };
            for format in formats {
                let key = keys::format_key(&graph, port, format);
                let suffix = format.suffix().unwrap_or("raw");
                let hz = max_hz
                    .get(&format!("{port}/{suffix}"))
                    .or_else(|| max_hz.get(suffix))
                    .copied();
                let min_interval = match hz {
                    Some(h) if h > 0.0 => Duration::from_secs_f64(1.0 / h),
                    Some(h) => {
                        return Err(param_error(
                            "max_hz",
                            format!("{suffix}: {h} is not a positive rate"),
                        ));
                    }
                    None => Duration::ZERO,
                };
                let publisher = session
                    .declare_publisher(key.clone())
                    .encoding(format.encoding())
                    .congestion_control(if link {
                        CongestionControl::Block
                    } else {
                        CongestionControl::Drop
                    })
                    .priority(if link {
                        Priority::DataHigh
                    } else {
                        Priority::Data
                    })
                    .express(true)
                    .wait()
                    .with_context(ErrorKind::Transport, || {
                        format!("cannot declare Zenoh publisher {key}")
                    })?;
                let matching = Arc::new(AtomicBool::new(
                    publisher
                        .matching_status()
                        .wait()
                        .map(|m| m.matching())
                        .unwrap_or(false),
                ));
                let m = matching.clone();
                publisher
                    .matching_listener()
                    .callback(move |s| m.store(s.matching(), Ordering::Relaxed))
                    .background()
                    .wait()
                    .with_context(ErrorKind::Transport, || {
                        format!("cannot watch subscribers of {key}")
                    })?;
                channels.push(Channel {
                    port: port.clone(),
                    format,
                    key,
                    publisher,
                    matching,
                    min_interval,
                    last_put: None,
                    preview_range_m: preview_range_m.get(port).copied().unwrap_or(max_depth_m),
                });
            }
        }

        let latest: LatestFrames = Arc::default();
        let mut queryables = vec![];
        for ch in &channels {
            let latest = latest.clone();
            let (port, format, frame) = (ch.port.clone(), ch.format, node_of(&ch.port));
            let range = ch.preview_range_m;
            let q = session
                .declare_queryable(keys::latest_key(&ch.key))
                .callback(move |query| {
                    let Some((h, payload)) =
                        latest.lock().expect("not poisoned").get(&port).cloned()
                    else {
                        return;
                    };
                    match render(format, &h, &payload, &frame, range) {
                        Ok(bytes) => {
                            let _ = query
                                .reply(query.key_expr().clone(), bytes)
                                .encoding(format.encoding())
                                .wait();
                        }
                        Err(e) => {
                            let _ = query.reply_err(e).wait();
                        }
                    }
                })
                .wait()
                .with_context(ErrorKind::Transport, || {
                    format!("cannot declare queryable for {}", ch.key)
                })?;
            queryables.push(q);
        }
        let status_thread = if link {
            None
        } else {
            Some(spawn_status(ctx, &session)?)
        };
        Ok(Bridge {
            graph,
            link,
            importers,
            inputs,
            ports,
            channels,
            latest,
            queryables,
            status_thread,
            session,
        })
    }

    /// The keys that some remote subscriber matches now: the formats that are encoded.
    pub fn watched(&self) -> impl Iterator<Item = &str> {
        self.channels
            .iter()
            .filter(|c| c.matching.load(Ordering::Relaxed))
            .map(|c| c.key.as_str())
    }

    /// Forward every frame of every input, as it arrives, on each of its port's keys that
    /// a subscriber matches (within the key's rate limit), and pass each input's end on
    /// the moment it is reached; until every input has ended. A link first waits for each
    /// importing host to subscribe, and counts the frames no importer took as dropped.
    pub fn serve(&mut self, ctx: &NodeContext) -> Result<()> {
        let link = self.link;
        // A monitoring bridge looks for frames every few milliseconds instead of waking with
        // the graph's consumers; a link forwards each frame at once.
        let mut rx = if link {
            ctx.inputs_unaligned()?
        } else {
            ctx.inputs_unaligned()?.polled(MONITOR_POLL)
        };
        if link && !wait_for_importers(ctx, &self.session, &self.graph, &self.importers) {
            return Ok(());
        }
        tracing::info!(
            "Zenoh bridge: {} keys ({})",
            self.channels.len(),
            self.channels
                .iter()
                .map(|c| c.key.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        let mut errors = 0u64;
        // Inputs whose end-of-stream has been passed on: each port's travels the moment it
        // ends, so its remote consumers need not wait for the others.
        let mut ended: BTreeSet<String> = BTreeSet::new();
        while let Some(event) = rx.next_event()? {
            let set = match event {
                InputEvent::Set(set) => set,
                InputEvent::Ended(name) => {
                    end_of_stream(&self.channels, &self.ports, &self.inputs[&name]);
                    ended.insert(name);
                    continue;
                }
            };
            for (name, x) in set.iter() {
                let port = &self.inputs[name];
                {
                    let mut l = self.latest.lock().expect("not poisoned");
                    let slot = l
                        .entry(port.clone())
                        .or_insert_with(|| (*x.header(), vec![]));
                    slot.0 = *x.header();
                    slot.1.clear();
                    slot.1.extend_from_slice(x.bytes());
                }
                for ch in self.channels.iter_mut().filter(|c| &c.port == port) {
                    if !ch.matching.load(Ordering::Relaxed) {
                        if link {
                            // The importing host went away: counted, never blocking the graph.
                            ctx.count_dropped(1, 0);
                        }
                        continue;
                    }
                    if ch.last_put.is_some_and(|t| t.elapsed() < ch.min_interval) {
                        continue;
                    }
                    let range = ch.preview_range_m;
                    match render(ch.format, x.header(), x.bytes(), &node_of(port), range) {
                        Ok(bytes) => {
                            ch.last_put = Some(Instant::now());
                            if let Err(e) = ch.publisher.put(bytes).wait() {
                                tracing::warn!("{}: put failed: {e}", ch.key);
                            }
                        }
                        Err(e) => {
                            if errors == 0 {
                                tracing::warn!("{}: cannot encode: {e}", ch.key);
                            }
                            errors += 1;
                        }
                    }
                }
            }
        }
        // Stopped before every input ended: the rest end here, so remote consumers finish too.
        for (name, port) in &self.inputs {
            if !ended.contains(name) {
                end_of_stream(&self.channels, &self.ports, port);
            }
        }
        Ok(())
    }

    /// Stop the status thread, withdraw the queryables and close the session.
    pub fn close(self) {
        if let Some((stop, t)) = self.status_thread {
            stop.store(true, Ordering::Relaxed);
            let _ = t.join();
        }
        drop(self.queryables);
        let _ = self.session.close().wait();
    }
}

/// Put end-of-stream on the raw key of `port`, as a producer's last message.
fn end_of_stream(channels: &[Channel], ports: &BTreeMap<String, OutputSpec>, port: &str) {
    for ch in channels
        .iter()
        .filter(|c| c.format == Format::Raw && c.port == port)
    {
        let mut h = TensorHeader::new(ports[port].dtype, &[0]).expect("rank 1");
        h.flags = flags::END_OF_STREAM;
        let mut bytes = vec![];
        wire::encode(&h, &[], &mut bytes);
        let _ = ch.publisher.put(bytes).wait();
    }
}

fn node_of(port: &str) -> String {
    split_port(port)
        .map(|(n, _)| n.to_string())
        .unwrap_or_default()
}

fn render(
    format: Format,
    h: &TensorHeader,
    payload: &[u8],
    frame: &str,
    preview_range_m: f32,
) -> std::result::Result<Vec<u8>, String> {
    match format {
        Format::Raw => {
            let mut out = vec![];
            wire::encode(h, payload, &mut out);
            Ok(out)
        }
        Format::RosImage => encode::ros_image(h, payload, frame),
        Format::Preview => encode::png_preview(h, payload, preview_range_m),
        Format::Json => encode::json(h, payload),
    }
}

/// Block until every host that imports a port has subscribed to it, so that no frame is
/// put before anyone can receive it. `false` when stopped first.
fn wait_for_importers(
    ctx: &NodeContext,
    session: &zenoh::Session,
    graph: &str,
    importers: &BTreeMap<String, Vec<String>>,
) -> bool {
    let started = Instant::now();
    let mut last_log = Instant::now();
    for (port, hosts) in importers {
        for host in hosts {
            let key = keys::import_key(graph, port, host);
            loop {
                if !ctx.running() {
                    return false;
                }
                let found = session
                    .liveliness()
                    .get(&key)
                    .timeout(Duration::from_millis(500))
                    .wait()
                    .map(|r| r.recv().is_ok_and(|reply| reply.result().is_ok()))
                    .unwrap_or(false);
                if found {
                    break;
                }
                if last_log.elapsed() > Duration::from_secs(5) {
                    tracing::info!(
                        "waiting for host {host:?} to subscribe to {port} ({:.0} s)",
                        started.elapsed().as_secs_f64()
                    );
                    last_log = Instant::now();
                }
                ctx.sleep(Duration::from_millis(20));
            }
        }
    }
    true
}

type StatusThread = (Arc<AtomicBool>, std::thread::JoinHandle<()>);

/// Health of this host's nodes: kept fresh on a thread of its own (iceoryx2 ports stay on
/// the thread that made them), answered on `@status`, mirrored as liveliness tokens.
fn spawn_status(ctx: &NodeContext, session: &zenoh::Session) -> Result<StatusThread> {
    let graph = ctx.graph().clone();
    let reader = format!("{}@status", ctx.id());
    let status: Arc<Mutex<Vec<u8>>> = Arc::default();
    let key = keys::status_key(graph.name());
    let s = status.clone();
    let queryable = session
        .declare_queryable(&key)
        .callback(move |query| {
            let doc = s.lock().expect("not poisoned").clone();
            let _ = query
                .reply(query.key_expr().clone(), doc)
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .wait();
        })
        .wait()
        .with_context(ErrorKind::Transport, || {
            format!("cannot declare queryable {key}")
        })?;
    let stop = Arc::new(AtomicBool::new(false));
    let session = session.clone();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let stop2 = stop.clone();
    let t = std::thread::spawn(move || {
        let _queryable = queryable;
        let mut board = match StatusBoard::new(&graph, &reader) {
            Ok(b) => {
                let _ = ready_tx.send(Ok(()));
                b
            }
            Err(e) => {
                let _ = ready_tx.send(Err(e));
                return;
            }
        };
        let mut tokens: HashMap<String, zenoh::liveliness::LivelinessToken> = HashMap::new();
        while !stop2.load(Ordering::Relaxed) {
            let report = board.poll(Duration::from_secs(1));
            for (id, h) in &report.nodes {
                if h.alive && !tokens.contains_key(id) {
                    match session
                        .liveliness()
                        .declare_token(keys::alive_key(graph.name(), id))
                        .wait()
                    {
                        Ok(t) => {
                            tokens.insert(id.clone(), t);
                        }
                        Err(e) => tracing::warn!("cannot declare liveliness of {id}: {e}"),
                    }
                } else if !h.alive {
                    tokens.remove(id);
                }
            }
            *status.lock().expect("not poisoned") =
                serde_json::to_vec(&report).expect("status serialises");
            std::thread::sleep(Duration::from_millis(250));
        }
    });
    ready_rx
        .recv()
        .map_err(|_| Error::new(ErrorKind::Transport, "the status thread did not start"))??;
    Ok((stop, t))
}
