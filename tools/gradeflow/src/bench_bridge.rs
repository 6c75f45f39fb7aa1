//! `gradeflow bench bridge`: what the Zenoh bridge costs, measured on real graphs run by
//! the real supervisor, side by side in one invocation:
//! 1. local edge latency (synth → sink) without and with a bridge tapping the edge,
//!    alternating runs so the comparison sits inside the run-to-run noise it is judged by;
//! 2. the bridge's CPU with no remote subscriber, on the default graph's bridged outputs
//!    (three 128×256 depth maps and a metrics document) at its 10 Hz;
//! 3. a remote hop of a 1 MiB depth tensor between two supervisors on loopback, next to raw
//!    Zenoh put → subscriber of the same payload at the same rate.

use anyhow::{Context, Result, bail};
use clap::Args;
use gradeflow_bridge::session::ZenohOptions;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(Args)]
pub struct BridgeArgs {
    /// Runs of each configuration of the latency comparison (alternating).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Frames per latency run (at 50 Hz).
    #[arg(long, default_value_t = 300)]
    frames: u64,
    /// Seconds of the CPU measurement at 10 Hz.
    #[arg(long, default_value_t = 30)]
    cpu_seconds: u64,
    /// Frames of the remote hop (at 20 Hz).
    #[arg(long, default_value_t = 200)]
    hop_frames: u64,
    /// Write the results as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Serialize)]
struct LatencyRun {
    bridge: bool,
    p50_ms: f64,
    p99_ms: f64,
}

#[derive(Serialize)]
struct Hop {
    path: &'static str,
    frames: u64,
    p50_ms: f64,
    p99_ms: f64,
}

#[derive(Serialize)]
struct Report {
    machine: String,
    edge_latency: Vec<LatencyRun>,
    bridge_cpu_percent_of_one_core: f64,
    bridge_cpu_ms: f64,
    cpu_window_s: f64,
    remote_hop_1mib: Vec<Hop>,
}

/// A TCP port on loopback that nothing listens on now.
pub fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// `gradeflow run GRAPH ARGS… --summary OUT.json`, quiet, its output in `OUT.log`/`OUT.err`.
fn gradeflow_run(graph: &Path, out: &Path, args: &[&str]) -> Result<Command> {
    let file = |ext: &str| out.with_extension(ext);
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.arg("run")
        .arg(graph)
        .args(["--status-every", "0", "--summary"])
        .arg(file("json"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(file("log"))?)
        .stderr(std::fs::File::create(file("err"))?);
    Ok(cmd)
}

fn read_summary(out: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(out.with_extension("json"))?;
    Ok(serde_json::from_str(&text)?)
}

/// `gradeflow run` of `text` (with `{name}` replaced) in `dir`; returns its summary.
fn run_graph(dir: &Path, file: &str, text: &str, args: &[&str]) -> Result<serde_json::Value> {
    let stem = file.trim_end_matches(".toml");
    let name = format!("bench-{}-{stem}", std::process::id());
    let graph = dir.join(file);
    std::fs::write(&graph, text.replace("{name}", &name))?;
    let out = dir.join(stem);
    if !gradeflow_run(&graph, &out, args)?.status()?.success() {
        bail!(
            "gradeflow run {} failed; see {}",
            graph.display(),
            dir.display()
        );
    }
    read_summary(&out)
}

fn ms(v: &serde_json::Value, node: &str, field: &str) -> Result<f64> {
    v["nodes"][node][field]
        .as_f64()
        .with_context(|| format!("summary has no nodes.{node}.{field}: {v}"))
}

fn edge_graph(bridge: Option<u16>) -> String {
    let mut g = String::from(
        r#"[graph]
name = "{name}"
[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 50.0, dtype = "f32", shape = [128, 256] }
[node.outputs.tensor]
dtype = "f32"
shape = [128, 256]
[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { x = "src/tensor" }
"#,
    );
    if let Some(port) = bridge {
        g += &format!(
            r#"[[node]]
id = "bridge"
exec = "gradeflow-bridge"
params = {{ listen = ["tcp/127.0.0.1:{port}"] }}
inputs = {{ x = {{ from = "src/tensor", queue = 1, overflow = "latest" }} }}
"#
        );
    }
    g
}

fn cpu_graph(port: u16) -> String {
    let mut g = String::from("[graph]\nname = \"{name}\"\n");
    for id in ["cfar", "radar_depth", "diffusion"] {
        g += &format!(
            "[[node]]\nid = \"{id}\"\nexec = \"gradeflow-synth\"\nparams = {{ rate_hz = 10.0, dtype = \"f32\", shape = [128, 256] }}\n[node.outputs.tensor]\ndtype = \"f32\"\nshape = [128, 256]\n"
        );
    }
    g += "[[node]]\nid = \"metrics\"\nexec = \"gradeflow-synth\"\nparams = { rate_hz = 10.0, dtype = \"u8\", shape = [8192] }\n[node.outputs.tensor]\ndtype = \"u8\"\nshape = [8192]\n";
    g += &format!(
        "[[node]]\nid = \"bridge\"\nexec = \"gradeflow-bridge\"\nparams = {{ listen = [\"tcp/127.0.0.1:{port}\"] }}\n[node.inputs]\n"
    );
    for id in ["cfar", "radar_depth", "diffusion", "metrics"] {
        g += &format!("{id} = {{ from = \"{id}/tensor\", queue = 1, overflow = \"latest\" }}\n");
    }
    g
}

fn hop_graph(port: u16) -> String {
    format!(
        r#"[graph]
name = "{{name}}"
default_host = "robot"
[hosts.robot]
endpoint = "tcp/127.0.0.1:{port}"
[hosts.gpu]
[[node]]
id = "src"
exec = "gradeflow-synth"
params = {{ rate_hz = 20.0, dtype = "f32", shape = [512, 512] }}
[node.outputs.tensor]
dtype = "f32"
shape = [512, 512]
[[node]]
id = "sink"
host = "gpu"
exec = "gradeflow-sink"
inputs = {{ x = "src/tensor" }}
"#
    )
}

/// Raw Zenoh: one session puts 1 MiB (with its send time inside) at 20 Hz; a second
/// session, connected over loopback TCP, receives and measures.
fn raw_zenoh(frames: u64, bytes: usize) -> Result<Hop> {
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let publisher_session = ZenohOptions {
        listen: vec![endpoint.clone()],
        ..ZenohOptions::default()
    }
    .open()?;
    let subscriber_session = ZenohOptions {
        connect: vec![endpoint],
        ..ZenohOptions::default()
    }
    .open()?;
    let (tx, rx) = std::sync::mpsc::channel::<u64>();
    let _sub = subscriber_session
        .declare_subscriber("bench/raw")
        .callback(move |s| {
            let b = s.payload().to_bytes();
            let sent = u64::from_le_bytes(b[..8].try_into().expect("8 bytes"));
            let _ = tx.send(gradeflow_core::tensor::now_ns().saturating_sub(sent));
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let publisher = publisher_session
        .declare_publisher("bench/raw")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let deadline = Instant::now() + Duration::from_secs(10);
    while !publisher
        .matching_status()
        .wait()
        .is_ok_and(|m| m.matching())
    {
        if Instant::now() > deadline {
            bail!("raw Zenoh subscriber never matched");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut payload = vec![0u8; bytes];
    let mut latencies = vec![];
    let period = Duration::from_millis(50);
    let start = Instant::now();
    for i in 0..frames {
        let due = start + period * i as u32;
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        payload[..8].copy_from_slice(&gradeflow_core::tensor::now_ns().to_le_bytes());
        publisher
            .put(payload.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        while let Ok(l) = rx.try_recv() {
            latencies.push(l);
        }
    }
    while let Ok(l) = rx.recv_timeout(Duration::from_millis(500)) {
        latencies.push(l);
    }
    latencies.sort_unstable();
    let q = |p: f64| latencies[((latencies.len() - 1) as f64 * p).round() as usize] as f64 / 1e6;
    if latencies.is_empty() {
        bail!("raw Zenoh delivered nothing");
    }
    Ok(Hop {
        path: "raw zenoh put -> subscriber",
        frames: latencies.len() as u64,
        p50_ms: q(0.5),
        p99_ms: q(0.99),
    })
}

pub fn run(args: BridgeArgs) -> Result<ExitCode> {
    let dir = crate::bench::tempdir()?;
    let machine = crate::bench::machine();
    let load = || std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "gradeflow bench bridge — {machine}; load average at start {}",
        load().trim()
    );

    println!(
        "1. local edge synth -> sink, f32 128x256 at 50 Hz, {} frames per run",
        args.frames
    );
    let frames = args.frames.to_string();
    let mut runs = vec![];
    for r in 0..args.repeats {
        for bridge in [false, true] {
            let port = free_port()?;
            let file = format!("edge-{r}-{}.toml", if bridge { "bridge" } else { "plain" });
            let s = run_graph(
                &dir,
                &file,
                &edge_graph(bridge.then_some(port)),
                &["--frames", &frames],
            )?;
            let run = LatencyRun {
                bridge,
                p50_ms: ms(&s, "sink", "latency_p50_ms")?,
                p99_ms: ms(&s, "sink", "latency_p99_ms")?,
            };
            println!(
                "   run {r} {:<14} p50 {:>7.3} ms   p99 {:>7.3} ms",
                if bridge { "with bridge" } else { "without" },
                run.p50_ms,
                run.p99_ms
            );
            runs.push(run);
        }
    }
    let stats = |bridge: bool, f: fn(&LatencyRun) -> f64| {
        let v: Vec<f64> = runs.iter().filter(|r| r.bridge == bridge).map(f).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let spread =
            v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min);
        (mean, spread)
    };
    for (what, f) in [
        ("p50", (|r: &LatencyRun| r.p50_ms) as fn(&LatencyRun) -> f64),
        ("p99", |r: &LatencyRun| r.p99_ms),
    ] {
        let (a, sa) = stats(false, f);
        let (b, sb) = stats(true, f);
        // The noise is the baseline's own run-to-run range.
        let verdict = if (b - a).abs() <= sa {
            "within the noise"
        } else {
            "ABOVE the noise"
        };
        println!(
            "   {what}: without {a:.3} ms (run-to-run range {sa:.3}), with {b:.3} ms (range {sb:.3}); change {:+.3} ms: {verdict}",
            b - a
        );
    }

    println!(
        "\n2. bridge CPU, no remote subscriber: 3 x f32 128x256 + 8 KiB document at 10 Hz, {} s",
        args.cpu_seconds
    );
    let port = free_port()?;
    let s = run_graph(
        &dir,
        "cpu.toml",
        &cpu_graph(port),
        &["--duration", &format!("{}s", args.cpu_seconds)],
    )?;
    let cpu_ms = ms(&s, "bridge", "cpu_ms")?;
    let window = s["duration_s"]
        .as_f64()
        .context("summary has no duration_s")?;
    let percent = cpu_ms / (window * 1e3) * 100.0;
    println!(
        "   bridge CPU {cpu_ms:.0} ms over {window:.1} s = {percent:.2} % of one core (start-up included)"
    );

    println!(
        "\n3. remote hop, f32 512x512 (1 MiB) at 20 Hz, {} frames",
        args.hop_frames
    );
    let port = free_port()?;
    let graph = dir.join("hop.toml");
    let name = format!("bench-{}-hop", std::process::id());
    std::fs::write(&graph, hop_graph(port).replace("{name}", &name))?;
    let spawn = |host: &str, extra: &[&str]| -> Result<std::process::Child> {
        let args = [&["--host", host][..], extra].concat();
        Ok(gradeflow_run(&graph, &dir.join(format!("hop-{host}")), &args)?.spawn()?)
    };
    let hop_frames = args.hop_frames.to_string();
    let mut gpu = spawn("gpu", &[])?;
    let mut robot = spawn("robot", &["--frames", &hop_frames])?;
    let (a, b) = (robot.wait()?, gpu.wait()?);
    if !a.success() || !b.success() {
        bail!("the two-host run failed; see {}", dir.display());
    }
    let s = read_summary(&dir.join("hop-gpu"))?;
    let hop = Hop {
        path: "gradeflow: iceoryx2 -> @export -> zenoh -> @import -> iceoryx2",
        frames: s["nodes"]["sink"]["frames"].as_u64().unwrap_or(0),
        p50_ms: ms(&s, "sink", "latency_p50_ms")?,
        p99_ms: ms(&s, "sink", "latency_p99_ms")?,
    };
    let raw = raw_zenoh(args.hop_frames, 512 * 512 * 4)?;
    for h in [&hop, &raw] {
        println!(
            "   {:<62} {:>5} frames  p50 {:>7.3} ms  p99 {:>7.3} ms",
            h.path, h.frames, h.p50_ms, h.p99_ms
        );
    }
    println!("\nload average at the end {}", load().trim());
    let report = Report {
        machine,
        edge_latency: runs,
        bridge_cpu_percent_of_one_core: percent,
        bridge_cpu_ms: cpu_ms,
        cpu_window_s: window,
        remote_hop_1mib: vec![hop, raw],
    };
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
