//! The `gradeflow-bridge-import` node: the receiving end of a multi-host link (the supervisor adds it
//! as `@import`). It subscribes to the outputs of other hosts that nodes here read and
//! publishes each into local shared memory under its producer's own service, with the
//! producer's frame id, acquisition time and flags. Frames lost on the way (gaps in the
//! producer's sequence numbers) and malformed messages are counted; end-of-stream is
//! passed on.
//!
//! It never listens: it only connects to the producing hosts' endpoints named in the graph
//! file, so no other peer can reach the session that writes into the graph. Access
//! control is enforced where peers connect in (exports, bridges), which is also the only
//! side that learns a connecting peer's user name.
//!
//! The node is its [`contract`] and its body [`run`].

use crate::keys;
use crate::session::ZenohOptions;
use gradeflow_core::prelude::*;
use gradeflow_core::wire;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;
use zenoh::Wait;

/// The node's params.
#[derive(Params)]
pub struct ImportParams {
    /// ports (node/output) of other hosts to republish here
    pub imports: Vec<String>,
    /// Zenoh endpoints of the producing hosts
    #[param(default)]
    pub connect: Vec<String>,
    /// Zenoh json5 config file, relative to the graph
    #[param(path, need_not_exist)]
    pub zenoh_config: Option<PathBuf>,
    /// messages held between Zenoh and shared memory; when full, Zenoh back-pressure reaches
    /// the sender
    #[param(min = 1.0, default = 8)]
    pub queue: usize,
}

/// What the node accepts: no inputs; it publishes on behalf of the remote producers of the
/// ports it imports.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-bridge-import",
        "publishes outputs of other hosts, received over Zenoh, into this host's graph",
    )
    .params::<ImportParams>()
}

struct Port {
    name: String,
    out: Output,
    /// (epoch, seq) of the producer's last message.
    last: Option<(u32, u64)>,
    ended: bool,
}

/// Subscribe to every imported port over Zenoh (announcing each with a liveliness token,
/// which the sending host waits for) and republish what arrives under its producer's
/// service, until every port has ended or the node is stopped. Lost and malformed messages
/// are counted as dropped.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let ImportParams {
        imports,
        connect,
        zenoh_config,
        queue,
    } = ctx.params()?;
    let options = ZenohOptions {
        config: zenoh_config,
        listen: vec![],
        connect,
    };
    let graph = ctx.graph().name().to_string();
    let host = ctx.graph().host().unwrap_or("local").to_string();
    let mut ports = imports
        .iter()
        .map(|p| {
            Ok(Port {
                name: p.clone(),
                out: ctx.remote_output(p)?,
                last: None,
                ended: false,
            })
        })
        .collect::<Result<Vec<_>>>()?;

    let session = options.open_outbound_only()?;
    // One bounded queue for all ports: a full queue blocks Zenoh's receiving thread, which
    // is how back-pressure reaches the sending host.
    let (tx, rx) = mpsc::sync_channel::<(usize, Vec<u8>)>(queue.max(1));
    let mut subscribers = vec![];
    let mut tokens = vec![];
    for (i, p) in ports.iter().enumerate() {
        let key = keys::port_key(&graph, &p.name);
        let tx = tx.clone();
        let sub = session
            .declare_subscriber(&key)
            .callback(move |sample| {
                let _ = tx.send((i, sample.payload().to_bytes().into_owned()));
            })
            .wait()
            .with_context(ErrorKind::Transport, || {
                format!("cannot subscribe to {key}")
            })?;
        subscribers.push(sub);
        let token = session
            .liveliness()
            .declare_token(keys::import_key(&graph, &p.name, &host))
            .wait()
            .with_context(ErrorKind::Transport, || {
                format!("cannot declare liveliness for {key}")
            })?;
        tokens.push(token);
    }
    drop(tx);
    tracing::info!("importing {} over Zenoh", imports.join(", "));
    while ctx.running() && ports.iter().any(|p| !p.ended) {
        let (i, bytes) = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(m) => m,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let p = &mut ports[i];
        let (h, payload) = match wire::decode(&bytes) {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!("{}: malformed message: {e}", p.name);
                ctx.count_dropped(0, 1);
                continue;
            }
        };
        if let Some((epoch, seq)) = p.last
            && epoch == h.epoch
            && h.seq > seq + 1
        {
            ctx.count_dropped(h.seq - seq - 1, 0);
        }
        p.last = Some((h.epoch, h.seq));
        if h.is_end_of_stream() {
            p.ended = true;
            p.out.finish()?;
            continue;
        }
        if h.dtype() != Some(p.out.spec().dtype) {
            tracing::warn!(
                "{}: a {:?} tensor arrived for a port declared {}",
                p.name,
                h.dtype(),
                p.out.spec().dtype
            );
            ctx.count_dropped(0, 1);
            continue;
        }
        let meta = FrameMeta {
            frame_id: h.frame_id,
            acq_time_ns: h.acq_time_ns,
            flags: h.flags,
        };
        if let Err(e) = p
            .out
            .publish(meta, h.shape(), |buf| buf.copy_from_slice(payload))
        {
            // A tensor that does not fit the declared port was sent by a peer that does not
            // share this graph file.
            tracing::warn!("{}: {e}", p.name);
            ctx.count_dropped(0, 1);
        }
    }
    drop(subscribers);
    let _ = session.close().wait();
    Ok(())
}
