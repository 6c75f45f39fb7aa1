//! `gradeflow-foxglove`: a Foxglove WebSocket server (subprotocol `foxglove.sdk.v1`, the
//! current name of `foxglove.websocket.v1`, with the same messages) that
//! shows its inputs live, with the same views and topics as a recording's: depth maps as
//! `foxglove.RawImage` (32FC1), RGB as `foxglove.CompressedImage`, back-projected depth as
//! `foxglove.PointCloud`, small tensors (metrics) as JSON. Open Foxglove, "Open connection",
//! `ws://HOST:PORT`. Views are rendered only while a client is subscribed to them. Give its
//! inputs `overflow = "latest"` so that a slow viewer never holds the graph back.

use gradeflow_core::graph::{OutputSpec, split_port};
use gradeflow_core::prelude::*;
use gradeflow_mcap::view::{self, ViewsEntry};
use std::collections::BTreeMap;
use std::process::ExitCode;

#[derive(Params)]
struct FoxgloveParams {
    /// address to listen on (0.0.0.0 for other machines)
    #[param(default = "127.0.0.1")]
    host: String,
    /// TCP port
    #[param(min = 0.0, max = 65535.0, default = 8765)]
    port: u16,
    /// Foxglove views per port, e.g. { "camera/depth" = ["raw_image", { kind = "point_cloud",
    /// intrinsics = "camera/intrinsics" }] }
    #[param(default)]
    views: BTreeMap<String, ViewsEntry>,
    /// views chosen by dtype and shape for ports without a `views` entry
    #[param(default = true)]
    auto_views: bool,
}

fn main() -> ExitCode {
    let contract = Contract::new(
        "gradeflow-foxglove",
        "serves its inputs live to Foxglove over the Foxglove WebSocket protocol",
    )
    .any_inputs()
    .params::<FoxgloveParams>();
    run_node(contract, serve)
}

fn serve(ctx: &mut NodeContext) -> Result<()> {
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

    let fox = foxglove::Context::new();
    let mut channels = vec![];
    for v in &plan {
        let ch = fox
            .channel_builder(v.topic.as_str())
            .message_encoding(v.message_encoding())
            .schema(v.schema())
            .build_raw()
            .with_context(ErrorKind::Transport, || {
                format!("cannot create Foxglove channel {}", v.topic)
            })?;
        channels.push(ch);
    }
    let server = foxglove::WebSocketServer::new()
        .name(format!("gradeflow {}", ctx.graph().name()))
        .bind(host.as_str(), port)
        .context(&fox)
        .start_blocking()
        .with_context(ErrorKind::Transport, || {
            format!("cannot start the Foxglove server on {host}:{port}")
        })?;
    tracing::info!(
        "Foxglove WebSocket server on ws://{host}:{}: {} topics ({})",
        server.port(),
        plan.len(),
        plan.iter()
            .map(|v| v.topic.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );

    let mut renderer = view::Renderer::default();
    let mut errors = 0u64;
    let mut rx = ctx.inputs_unaligned()?;
    while let Some(set) = rx.recv()? {
        for (name, x) in set.iter() {
            let p = &inputs[name];
            renderer.observe(p, x.header(), x.bytes());
            for (v, ch) in plan.iter().zip(&channels) {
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
    server.stop().wait_blocking();
    Ok(())
}
