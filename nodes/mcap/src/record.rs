//! The `gradeflow-record` node, [`contract`] and [`run`]: writes every tensor arriving on
//! its inputs to an MCAP file, with Foxglove views of them. Each input is recorded on its
//! own (no alignment), under the port it comes from (`camera/depth`). On lossless inputs
//! (the default) a recorder that falls behind holds its producers back instead of losing
//! frames, and says so; on latest-only inputs what the ring drops is counted per topic. A
//! failed write (a full disk) stops the recording, keeps the file readable up to its last
//! message and counts what was lost.

use crate::view::{self, ViewsEntry};
use crate::writer::RecordingWriter;
use gradeflow_core::graph::{Graph, OutputSpec, split_port};
use gradeflow_core::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The recorder's params.
#[derive(Params)]
pub struct RecordParams {
    /// the MCAP file to write (relative to the graph file)
    #[param(path, need_not_exist)]
    pub path: PathBuf,
    /// Foxglove views per port, e.g. { "camera/depth" = "raw_image" }
    #[param(default)]
    pub views: BTreeMap<String, ViewsEntry>,
    /// views chosen by dtype and shape for ports without a `views` entry
    #[param(default = true)]
    pub auto_views: bool,
    /// warn when a frame reaches the recorder this long after it was published
    #[param(min = 0.0, default = 1000.0)]
    pub lag_warn_ms: f64,
    /// write a JSON report (counts, MB/s, losses) here at exit
    #[param(path, need_not_exist)]
    pub report: Option<PathBuf>,
}

#[derive(Default, Serialize)]
struct TopicReport {
    received: u64,
    written: u64,
    /// Sequence gaps: frames the producer sent that never reached the recorder.
    lost_upstream: u64,
    /// Frames received after writing failed.
    lost_write: u64,
    #[serde(skip)]
    last: Option<(u32, u64)>,
}

#[derive(Serialize)]
struct Report {
    path: String,
    messages: u64,
    bytes: u64,
    seconds: f64,
    mb_per_s: f64,
    lost: u64,
    view_errors: u64,
    max_lag_ms: f64,
    error: Option<String>,
    topics: BTreeMap<String, TopicReport>,
}

/// What the recorder accepts: any inputs, each recorded on its own.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-record",
        "records its inputs, bit-exact, to an MCAP file with Foxglove views",
    )
    .any_inputs()
    .params::<RecordParams>()
}

/// Record every tensor of every input until all have ended, then finish the file and
/// write the report; a failed write keeps the file readable and fails the node.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let usage = |name: &str, message: String| Error::Param {
        name: name.into(),
        message,
    };
    let RecordParams {
        path,
        views,
        auto_views,
        lag_warn_ms,
        report: report_path,
    } = ctx.params()?;
    let lag_warn = lag_warn_ms * 1e6;

    // input name → (port, declared spec)
    let mut inputs: BTreeMap<String, (String, OutputSpec)> = BTreeMap::new();
    for (name, input) in &ctx.spec().inputs {
        let Some(from) = input.0.from.as_ref() else {
            continue;
        };
        let port = from.to_string();
        let (node, out) = split_port(&port).expect("checked when the graph was loaded");
        let spec = ctx
            .graph()
            .output(node, out)
            .cloned()
            .ok_or_else(|| Error::Port(format!("{port} is not declared")))?;
        inputs.insert(name.clone(), (port, spec));
    }
    let ports: Vec<(String, OutputSpec)> = inputs.values().cloned().collect();
    let plan = view::plan(&ports, &views, auto_views).map_err(|e| usage("views", e))?;

    let mut file = RecordingWriter::create(&path).context(ErrorKind::Io, "cannot record")?;
    file.attach_graph(&graph_without(ctx.graph(), ctx.id()))
        .context(ErrorKind::Io, "cannot record")?;
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    for (port, spec) in &ports {
        if !channels.contains_key(port) {
            channels.insert(
                port.clone(),
                file.add_tensor_channel(port, spec)
                    .context(ErrorKind::Io, "cannot record")?,
            );
        }
    }
    let mut view_channels = vec![];
    for v in &plan {
        view_channels.push(
            file.add_channel(&v.topic, &v.schema(), v.message_encoding())
                .context(ErrorKind::Io, "cannot record")?,
        );
    }
    tracing::info!(
        "recording {} ports and {} views to {}",
        channels.len(),
        plan.len(),
        path.display()
    );

    let mut topics: BTreeMap<String, TopicReport> = BTreeMap::new();
    let mut renderer = view::Renderer::default();
    let mut view_errors = 0u64;
    let mut max_lag_ns = 0u64;
    let started = Instant::now();
    let mut last_progress = Instant::now();
    let mut last_lag_warning: Option<Instant> = None;
    let mut rx = ctx.inputs_unaligned()?;
    while let Some(set) = rx.recv()? {
        for (name, x) in set.iter() {
            let (port, _) = &inputs[name];
            let h = *x.header();
            let t = topics.entry(port.clone()).or_default();
            t.received += 1;
            if let Some((epoch, seq)) = t.last
                && epoch == h.epoch
            {
                t.lost_upstream += h.seq.saturating_sub(seq + 1);
            }
            t.last = Some((h.epoch, h.seq));
            let now = now_ns();
            let lag = now.saturating_sub(h.pub_time_ns);
            max_lag_ns = max_lag_ns.max(lag);
            if lag as f64 > lag_warn && last_lag_warning.is_none_or(|w| w.elapsed().as_secs() >= 5)
            {
                last_lag_warning = Some(Instant::now());
                tracing::warn!(
                    "{port}: frame {} reached the recorder {:.0} ms after it was published: \
                     the recorder is not keeping up (lossless inputs hold the producers back; \
                     latest-only ones drop, counted)",
                    h.frame_id,
                    lag as f64 / 1e6
                );
            }
            if file.failed().is_some() {
                t.lost_write += 1;
                continue;
            }
            if let Err(e) = file.write_tensor(channels[port], &h, x.bytes(), now) {
                tracing::error!(
                    "{e}; the file stays readable up to its last message, and every frame from here on is counted as lost"
                );
                t.lost_write += 1;
                continue;
            }
            t.written += 1;
            renderer.observe(port, &h, x.bytes());
            for (v, &ch) in plan.iter().zip(&view_channels) {
                if &v.port != port {
                    continue;
                }
                match renderer.render(v, &h, x.bytes()) {
                    Ok(Some(msg)) => {
                        // A view lost to a failed write is counted with its tensor's topic.
                        let _ = file.write(ch, h.seq as u32, now, h.pub_time_ns, &msg);
                    }
                    Ok(None) => {}
                    Err(e) => {
                        if view_errors == 0 {
                            tracing::warn!("{}: cannot render view: {e}", v.topic);
                        }
                        view_errors += 1;
                    }
                }
            }
        }
        if last_progress.elapsed() >= Duration::from_secs(10) {
            last_progress = Instant::now();
            let secs = started.elapsed().as_secs_f64();
            tracing::info!(
                "recorded {} messages, {:.1} MB ({:.1} MB/s), {} lost",
                file.messages,
                file.bytes as f64 / 1e6,
                file.bytes as f64 / 1e6 / secs,
                lost(&topics)
            );
        }
    }

    let error = file.failed().map(str::to_string);
    if error.is_some() {
        // What was handed to the file before it failed may not all have reached the disk:
        // count what is there, which is what a reader gets.
        let on_disk = on_disk(&path);
        for (port, t) in topics.iter_mut() {
            let n = on_disk.get(port).copied().unwrap_or(0);
            t.written = n.min(t.received);
            t.lost_write = t.received - t.written;
        }
    }
    let seconds = started.elapsed().as_secs_f64();
    let mut summary = BTreeMap::new();
    for (port, t) in &topics {
        summary.insert(
            port.clone(),
            format!(
                "received {} written {} lost_upstream {} lost_write {}",
                t.received, t.written, t.lost_upstream, t.lost_write
            ),
        );
    }
    let report = Report {
        path: path.display().to_string(),
        messages: file.messages,
        bytes: file.bytes,
        seconds,
        mb_per_s: file.bytes as f64 / 1e6 / seconds.max(1e-9),
        lost: lost(&topics),
        view_errors,
        max_lag_ms: max_lag_ns as f64 / 1e6,
        error: error.clone(),
        topics,
    };
    let finished = if error.is_none() {
        file.finish(summary).context(ErrorKind::Io, "cannot record")
    } else {
        Ok(())
    };
    tracing::info!(
        "recording {} ended: {} messages, {:.1} MB in {:.1} s ({:.1} MB/s), {} lost, most behind {:.0} ms",
        report.path,
        report.messages,
        report.bytes as f64 / 1e6,
        seconds,
        report.mb_per_s,
        report.lost,
        report.max_lag_ms
    );
    if let Some(file) = report_path {
        let json = serde_json::to_string_pretty(&report)
            .context(ErrorKind::Io, "cannot serialise the report")?;
        std::fs::write(&file, json)
            .with_context(ErrorKind::Io, || format!("cannot write {}", file.display()))?;
    }
    finished?;
    match error {
        Some(e) => Err(Error::new(
            ErrorKind::Io,
            format!(
                "recording {} stopped early ({e}); {} frames lost",
                report.path, report.lost
            ),
        )),
        None => Ok(()),
    }
}

/// Tensor messages per port that read back from a recording.
fn on_disk(path: &std::path::Path) -> BTreeMap<String, u64> {
    let mut counts = BTreeMap::new();
    let Ok(mut r) = crate::reader::RecordingReader::open(path) else {
        return counts;
    };
    while let Ok(Some(m)) = r.next_message() {
        if m.channel.is_tensor() {
            *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
        }
    }
    counts
}

/// The graph as it was recorded, without this recorder: a replay of it must not record
/// over the file it reads. Read again from its source, so that what is attached is the
/// file as written (no host view, no profile applied).
fn graph_without(graph: &Graph, id: &str) -> String {
    let Ok(mut recorded) = Graph::parse(&graph.path, graph.source.clone()) else {
        return graph.source.clone();
    };
    recorded.retain_nodes(|n| *n.id != id);
    recorded.to_toml().unwrap_or_else(|_| graph.source.clone())
}

fn lost(topics: &BTreeMap<String, TopicReport>) -> u64 {
    topics
        .values()
        .map(|t| t.lost_upstream + t.lost_write)
        .sum()
}
