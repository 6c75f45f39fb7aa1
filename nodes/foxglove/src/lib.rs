//! `gradeflow-foxglove`: a Foxglove WebSocket server (subprotocol `foxglove.sdk.v1`, the
//! current name of `foxglove.websocket.v1`, with the same messages) that
//! shows its inputs live, with the same views and topics as a recording's: depth maps as
//! `foxglove.RawImage` (32FC1), RGB as `foxglove.CompressedImage`, back-projected depth as
//! `foxglove.PointCloud`, small tensors (metrics) as JSON. Open Foxglove, "Open connection",
//! `ws://HOST:PORT`. Views are rendered only while a client is subscribed to them. Give its
//! inputs `overflow = "latest"` so that a slow viewer never holds the graph back.
//!
//! The node is its [`contract`] and its body [`run`]: a [`Server`] started on the graph's
//! ports, serving the inputs until they end, then stopped. `main` only hands them to
//! `run_node`, and `tests/in_process.rs` runs them in process through
//! `gradeflow_core::testing`, with a real WebSocket client on loopback.

#![warn(missing_docs)]

use gradeflow_core::graph::{OutputSpec, split_port};
use gradeflow_core::prelude::*;
use gradeflow_mcap::view::{self, View, ViewsEntry};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The node's params.
#[derive(Params)]
pub struct FoxgloveParams {
    /// address to listen on (0.0.0.0 for other machines)
    #[param(default = "127.0.0.1")]
    pub host: String,
    /// TCP port
    #[param(min = 0.0, max = 65535.0, default = 8765)]
    pub port: u16,
    /// Foxglove views per port, e.g. { "camera/depth" = ["raw_image", { kind = "point_cloud",
    /// intrinsics = "camera/intrinsics" }] }
    #[param(default)]
    pub views: BTreeMap<String, ViewsEntry>,
    /// views chosen by dtype and shape for ports without a `views` entry
    #[param(default = true)]
    pub auto_views: bool,
}

/// What the node accepts: any inputs, each shown by its views; it publishes nothing.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-foxglove",
        "serves its inputs live to Foxglove over the Foxglove WebSocket protocol",
    )
    .any_inputs()
    .params::<FoxgloveParams>()
}

/// Start the server, serve every input until all have ended, and stop it.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let mut server = Server::start(ctx)?;
    server.serve(ctx)?;
    server.stop();
    Ok(())
}

/// The WebSocket server of a node, with one Foxglove channel per view of its inputs.
pub struct Server {
    /// Input name → the port (`node/output`) it reads.
    inputs: BTreeMap<String, String>,
    plan: Vec<View>,
    channels: Vec<Arc<foxglove::RawChannel>>,
    handle: foxglove::WebSocketServerHandle,
    /// The context the channels belong to, kept for the server's lifetime.
    _context: Arc<foxglove::Context>,
}

impl Server {
    /// Plan the views of the node's inputs from the ports the graph declares (as the
    /// `views` and `auto_views` params say), advertise a channel for each, and start
    /// listening on `host`:`port`.
    pub fn start(ctx: &NodeContext) -> Result<Server> {
        let FoxgloveParams {
            host,
            port,
            views,
            auto_views,
        } = ctx.params()?;
        let mut inputs: BTreeMap<String, String> = BTreeMap::new();
        let mut ports: Vec<(String, OutputSpec)> = vec![];
        for (name, input) in &ctx.spec().inputs {
            let Some(from) = input.0.from.as_ref() else {
                continue;
            };
            let p = from.to_string();
            let (node, out) = split_port(&p).expect("checked when the graph was loaded");
            let spec = ctx
                .graph()
                .output(node, out)
                .cloned()
                .ok_or_else(|| Error::Port(format!("{p} is not declared")))?;
            inputs.insert(name.clone(), p.clone());
            if !ports.iter().any(|(q, _)| *q == p) {
                ports.push((p, spec));
            }
        }
        let plan = view::plan(&ports, &views, auto_views).map_err(|e| Error::Param {
            name: "views".into(),
            message: e,
        })?;

        let context = foxglove::Context::new();
        let mut channels = vec![];
        for v in &plan {
            let ch = context
                .channel_builder(v.topic.as_str())
                .message_encoding(v.message_encoding())
                .schema(v.schema())
                .build_raw()
                .with_context(ErrorKind::Transport, || {
                    format!("cannot create Foxglove channel {}", v.topic)
                })?;
            channels.push(ch);
        }
        let handle = foxglove::WebSocketServer::new()
            .name(format!("gradeflow {}", ctx.graph().name()))
            .bind(host.as_str(), port)
            .context(&context)
            .start_blocking()
            .with_context(ErrorKind::Transport, || {
                format!("cannot start the Foxglove server on {host}:{port}")
            })?;
        tracing::info!(
            "Foxglove WebSocket server on ws://{host}:{}: {} topics ({})",
            handle.port(),
            plan.len(),
            plan.iter()
                .map(|v| v.topic.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        Ok(Server {
            inputs,
            plan,
            channels,
            handle,
            _context: context,
        })
    }

    /// The TCP port the server listens on (the one the OS chose for `port = 0`).
    pub fn port(&self) -> u16 {
        self.handle.port()
    }

    /// The topics some client is subscribed to now: the views that are rendered.
    pub fn watched(&self) -> impl Iterator<Item = &str> {
        self.plan
            .iter()
            .zip(&self.channels)
            .filter(|(_, ch)| ch.has_sinks())
            .map(|(v, _)| v.topic.as_str())
    }

    /// Render every frame of every input, as it arrives, into each of its port's views
    /// that a client is subscribed to, logged at the frame's acquisition time; until every
    /// input has ended. A frame a view cannot render is skipped (the first such is logged).
    pub fn serve(&mut self, ctx: &NodeContext) -> Result<()> {
        let mut renderer = view::Renderer::default();
        let mut errors = 0u64;
        let mut rx = ctx.inputs_unaligned()?;
        while let Some(set) = rx.recv()? {
            for (name, x) in set.iter() {
                let p = &self.inputs[name];
                renderer.observe(p, x.header(), x.bytes());
                for (v, ch) in self.plan.iter().zip(&self.channels) {
                    if &v.port != p || !ch.has_sinks() {
                        continue;
                    }
                    match renderer.render(v, x.header(), x.bytes()) {
                        Ok(Some(msg)) => ch.log_with_meta(
                            &msg,
                            foxglove::PartialMetadata {
                                log_time: Some(x.header().acq_time_ns),
                            },
                        ),
                        Ok(None) => {}
                        Err(e) => {
                            if errors == 0 {
                                tracing::warn!("{}: cannot render: {e}", v.topic);
                            }
                            errors += 1;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Stop the server, closing every client's connection, and wait until it has.
    pub fn stop(self) {
        self.handle.stop().wait_blocking();
    }
}
