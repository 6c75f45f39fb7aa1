//! `gradeflow monitor`: a live terminal view of a running graph from any machine, through
//! its Zenoh bridge: node health from `@status` queries, metric medians from the metrics
//! JSON, and optionally the depth previews saved to a directory.

use anyhow::{Context, Result, bail};
use gradeflow_bridge::encode::Format;
use gradeflow_bridge::keys;
use gradeflow_bridge::session::{DEFAULT_ENDPOINT, ZenohOptions};
use gradeflow_bridge::status::Status;
use gradeflow_core::node::stop_requested;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::query::ConsolidationMode;

#[derive(clap::Args)]
pub struct MonitorArgs {
    /// The graph: its name, or its graph.toml. Without it, the first graph found.
    graph: Option<String>,
    /// Zenoh endpoint of the graph's bridge.
    #[arg(long, default_value = DEFAULT_ENDPOINT)]
    connect: String,
    /// Zenoh config file (json5) for TLS, credentials and the like.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Save every port's latest depth preview (PNG) in this directory.
    #[arg(long)]
    save: Option<PathBuf>,
    /// Seconds between refreshes.
    #[arg(long, default_value_t = 1.0)]
    every: f64,
    /// Stop after this long (e.g. `10s`); default: until Ctrl-C.
    #[arg(long, value_parser = humantime::parse_duration)]
    duration: Option<Duration>,
    /// Write the last view (status, metric medians, counts) as JSON here at exit.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// What arrived since the monitor started.
#[derive(Default, serde::Serialize)]
struct Seen {
    /// Latest metrics document per port.
    metrics: BTreeMap<String, serde_json::Value>,
    json_messages: u64,
    previews_saved: u64,
    status_replies: u64,
    /// Latest status per host.
    status: BTreeMap<String, Status>,
}

pub fn run(args: MonitorArgs) -> Result<ExitCode> {
    stop_requested(); // installs the SIGINT handler
    let options = ZenohOptions {
        config: args.zenoh_config.clone(),
        listen: vec![],
        connect: vec![args.connect.clone()],
    };
    let session = options.open()?;
    let graph = match &args.graph {
        Some(g) if g.ends_with(".toml") => {
            let text = std::fs::read_to_string(g).with_context(|| format!("cannot read {g}"))?;
            let v: toml::Value =
                toml::from_str(&text).with_context(|| format!("{g} is not TOML"))?;
            v.get("graph")
                .and_then(|t| t.get("name"))
                .and_then(|n| n.as_str())
                .with_context(|| format!("{g} has no [graph].name"))?
                .to_string()
        }
        Some(g) => g.clone(),
        None => discover(&session, &args.connect)?,
    };
    if let Some(dir) = &args.save {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let seen: Arc<Mutex<Seen>> = Arc::default();
    let mut subscribers = vec![];
    let mut wanted = vec![format!("gradeflow/{graph}/*/*/json")];
    if args.save.is_some() {
        wanted.push(format!("gradeflow/{graph}/*/*/preview"));
    }
    for key in wanted {
        let seen = seen.clone();
        let graph = graph.clone();
        let save = args.save.clone();
        let sub = session
            .declare_subscriber(&key)
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let Some((port, format)) = keys::parse_data_key(&graph, key) else {
                    return;
                };
                let bytes = sample.payload().to_bytes();
                let mut s = seen.lock().expect("not poisoned");
                match format {
                    Format::Json => {
                        s.json_messages += 1;
                        if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes)
                            && v.get("running").is_some()
                        {
                            s.metrics.insert(port.to_string(), v);
                        }
                    }
                    Format::Preview => {
                        if let Some(dir) = &save {
                            let file = dir.join(format!("{}.png", port.replace('/', "_")));
                            if std::fs::write(&file, &bytes).is_ok() {
                                s.previews_saved += 1;
                            }
                        }
                    }
                    _ => {}
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {key}: {e}"))?;
        subscribers.push(sub);
    }

    let started = Instant::now();
    let every = Duration::from_secs_f64(args.every.max(0.05));
    let tty = std::io::stdout().is_terminal();
    while !stop_requested() && args.duration.is_none_or(|d| started.elapsed() < d) {
        let replies = session
            .get(keys::status_key(&graph))
            .consolidation(ConsolidationMode::None)
            .timeout(Duration::from_millis(800))
            .wait()
            .map_err(|e| anyhow::anyhow!("status query failed: {e}"))?;
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result()
                && let Ok(st) = serde_json::from_slice::<Status>(&sample.payload().to_bytes())
            {
                let mut s = seen.lock().expect("not poisoned");
                s.status_replies += 1;
                s.status.insert(st.host.clone().unwrap_or_default(), st);
            }
        }
        let view = render(&graph, &args.connect, &seen.lock().expect("not poisoned"));
        let mut out = std::io::stdout().lock();
        if tty {
            let _ = write!(out, "\x1b[2J\x1b[H");
        }
        let _ = writeln!(out, "{view}");
        let _ = out.flush();
        drop(out);
        std::thread::sleep(every);
    }
    drop(subscribers);
    if let Some(path) = &args.json {
        let s = seen.lock().expect("not poisoned");
        std::fs::write(path, serde_json::to_string_pretty(&*s)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let _ = session.close().wait();
    Ok(ExitCode::SUCCESS)
}

/// The graph whose nodes announce themselves first.
fn discover(session: &zenoh::Session, endpoint: &str) -> Result<String> {
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && !stop_requested() {
        let replies = session
            .liveliness()
            .get("gradeflow/*/@alive/*")
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| anyhow::anyhow!("liveliness query failed: {e}"))?;
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result()
                && let Some(g) = sample.key_expr().as_str().split('/').nth(1)
            {
                return Ok(g.to_string());
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    bail!(
        "no running graph found through {endpoint}: name the graph, or check the bridge's endpoint"
    )
}

const METRICS: [&str; 5] = ["MAE", "AbsRel", "SSIM", "GE", "CD"];

fn render(graph: &str, endpoint: &str, s: &Seen) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(out, "gradeflow monitor — graph {graph:?} via {endpoint}");
    let _ = writeln!(
        out,
        "{:<16} {:<8} {:>6} {:>8} {:>9} {:>9} {:>8} {:>8}",
        "node", "host", "state", "Hz", "p50 ms", "p99 ms", "dropped", "restarts"
    );
    if s.status.is_empty() {
        let _ = writeln!(out, "  (no status yet: is a bridge running on this graph?)");
    }
    for (host, st) in &s.status {
        for (id, h) in &st.nodes {
            let state = if h.alive {
                "up"
            } else if h.finished {
                "done"
            } else {
                "down"
            };
            let _ = writeln!(
                out,
                "{id:<16} {:<8} {state:>6} {:>8.1} {:>9.2} {:>9.2} {:>8} {:>8}",
                if host.is_empty() { "-" } else { host },
                h.hz,
                h.latency_p50_ms,
                h.latency_p99_ms,
                h.dropped,
                h.restarts
            );
        }
    }
    for (port, doc) in &s.metrics {
        let _ = writeln!(
            out,
            "\nmetrics {port} (frame {}, running medians, all conditions)",
            doc["frame"]
        );
        let _ = writeln!(
            out,
            "{:<16} {:>7} {}",
            "method",
            "frames",
            METRICS.map(|m| format!("{m:>8}")).join(" ")
        );
        if let Some(methods) = doc["running"].as_object() {
            for (method, groups) in methods {
                let all = &groups["all"];
                let cells = METRICS.map(|m| match all["metrics"][m]["median"].as_f64() {
                    Some(v) => format!("{v:>8.3}"),
                    None => format!("{:>8}", "-"),
                });
                let _ = writeln!(out, "{method:<16} {:>7} {}", all["frames"], cells.join(" "));
            }
        }
    }
    if s.previews_saved > 0 {
        let _ = writeln!(out, "\n{} previews saved", s.previews_saved);
    }
    out
}
