//! `gradeflow record`, `replay` and `compare`: MCAP recordings from the command line.
//!
//! `record` and `replay` derive a graph from the one given — a recorder node added, or the
//! recorded sources replaced by replay nodes — and run it like `gradeflow run`. The derived
//! graph is written beside the graph it comes from (so its relative paths still resolve)
//! as a hidden file, and removed when the run ends.

use crate::{RunArgs, load, run_graph};
use anyhow::{Context, Result, bail};
use clap::Args;
use gradeflow_core::graph::{Graph, NodeSpec, Overflow, split_port};
use gradeflow_mcap::{compare as cmp, reader, view};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args)]
pub struct RecordArgs {
    graph: PathBuf,
    /// Ports to record, `node/output`, comma-separated (default: every output of the graph).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// The MCAP file to write.
    #[arg(short, long, default_value = "recording.mcap")]
    output: PathBuf,
    /// Record only the tensors, without Foxglove views.
    #[arg(long)]
    no_views: bool,
    /// Queue depth of the recorder's lossless inputs.
    #[arg(long, default_value_t = 8)]
    queue: usize,
    /// Write the recorder's report (counts, MB/s, losses) as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args)]
pub struct ReplayArgs {
    recording: PathBuf,
    /// Replay through this graph instead of the recorded one.
    #[arg(long)]
    graph: Option<PathBuf>,
    /// 1 = recorded speed, 2 = twice as fast, 0 = as fast as the graph takes frames.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Start over at the end.
    #[arg(long = "loop")]
    looping: bool,
    /// One frame per Enter on standard input.
    #[arg(long)]
    step: bool,
    /// Keep the recorded acquisition times (default: frames are stamped when replayed).
    #[arg(long)]
    original_times: bool,
    /// Also record the replayed graph's outputs of the recorded ports to this file.
    #[arg(long)]
    record: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args)]
pub struct ViewArgs {
    graph: PathBuf,
    /// Ports to show, comma-separated (default: every port with a Foxglove view).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Address of the Foxglove WebSocket server (0.0.0.0 for other machines).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    #[arg(long, default_value_t = 8765)]
    port: u16,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args)]
pub struct CompareArgs {
    a: PathBuf,
    b: PathBuf,
    /// Only these ports, comma-separated.
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Largest element difference accepted on a matched frame (0: bit-exact).
    #[arg(long, default_value_t = 0.0)]
    tolerance: f64,
    /// Write the comparison as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("cannot resolve {}", p.display()))
}

/// Add a recorder node recording `ports` of the graph to `path`.
fn add_recorder(
    g: &mut Graph,
    ports: &[String],
    path: &Path,
    views: bool,
    queue: usize,
    report: Option<&Path>,
) -> Result<()> {
    let id = g.free_id("record");
    g.add_node(NodeSpec::new(&id, "gradeflow-record"))?;
    for (i, port) in ports.iter().enumerate() {
        g.connect(port, &id, &format!("t{i}"))?.queue = queue;
    }
    g.set_param(&id, "path", path.display().to_string())?;
    g.set_param(&id, "auto_views", views)?;
    if let Some(r) = report {
        g.set_param(&id, "report", r.display().to_string())?;
    }
    Ok(())
}

/// Run `g`, derived from the graph the user gave, from a hidden file beside it.
fn run_derived(g: &Graph, purpose: &str, run: &RunArgs) -> Result<ExitCode> {
    match g.derive(purpose) {
        Ok(derived) => run_graph(&derived, run),
        Err(e) => {
            eprintln!("{e}");
            Ok(ExitCode::FAILURE)
        }
    }
}

pub fn record(args: RecordArgs) -> Result<ExitCode> {
    let Some(g) = load(&args.graph) else {
        return Ok(ExitCode::FAILURE);
    };
    let all: Vec<String> = g
        .nodes()
        .flat_map(|n| n.outputs.keys().map(move |o| format!("{}/{o}", n.id)))
        .collect();
    let topics = if args.topics.is_empty() {
        all.clone()
    } else {
        args.topics.clone()
    };
    for t in &topics {
        let known = split_port(t).and_then(|(n, o)| g.output(n, o)).is_some();
        if !known {
            bail!(
                "{}: no output {t:?} to record (outputs: {})",
                args.graph.display(),
                all.join(", ")
            );
        }
    }
    let output = absolute(&args.output)?;
    let report = args.report.as_deref().map(absolute).transpose()?;
    let mut g = g;
    add_recorder(
        &mut g,
        &topics,
        &output,
        !args.no_views,
        args.queue,
        report.as_deref(),
    )?;
    eprintln!("recording {} to {}", topics.join(", "), output.display());
    run_derived(&g, "record", &args.run)
}

pub fn view(args: ViewArgs) -> Result<ExitCode> {
    let Some(g) = load(&args.graph) else {
        return Ok(ExitCode::FAILURE);
    };
    let viewable: Vec<String> = g
        .nodes()
        .flat_map(|n| {
            n.outputs
                .iter()
                .filter(|(_, spec)| view::auto_view(spec).is_some())
                .map(move |(o, _)| format!("{}/{o}", n.id))
        })
        .collect();
    let topics = if args.topics.is_empty() {
        viewable.clone()
    } else {
        args.topics.clone()
    };
    for t in &topics {
        if split_port(t).and_then(|(n, o)| g.output(n, o)).is_none() {
            bail!(
                "{}: no output {t:?} to show (viewable: {})",
                args.graph.display(),
                viewable.join(", ")
            );
        }
    }
    let mut g = g;
    let id = g.free_id("foxglove");
    g.add_node(NodeSpec::new(&id, "gradeflow-foxglove"))?;
    for (i, port) in topics.iter().enumerate() {
        // A viewer takes the latest frame and never holds the graph back.
        let input = g.connect(port, &id, &format!("t{i}"))?;
        input.queue = 1;
        input.overflow = Overflow::Latest;
    }
    g.set_param(&id, "host", args.host.clone())?;
    g.set_param(&id, "port", i64::from(args.port))?;
    eprintln!(
        "showing {} in Foxglove: Open connection, ws://{}:{}",
        topics.join(", "),
        args.host,
        args.port
    );
    run_derived(&g, "view", &args.run)
}

pub fn replay(args: ReplayArgs) -> Result<ExitCode> {
    let recording = absolute(&args.recording)?;
    let recorded: Vec<String> = reader::recorded_ports(&recording)?
        .into_iter()
        .map(|c| c.topic)
        .collect();
    if recorded.is_empty() {
        bail!("{}: no tensors recorded", recording.display());
    }
    let graph_path = match &args.graph {
        Some(p) => p.clone(),
        None => {
            let source = reader::recorded_graph(&recording)?.with_context(|| {
                format!("{} carries no graph: pass --graph", recording.display())
            })?;
            let p = recording.with_extension("graph.toml");
            std::fs::write(&p, source)
                .with_context(|| format!("cannot write the recorded graph to {}", p.display()))?;
            eprintln!("the recorded graph is in {}", p.display());
            p
        }
    };
    let Some(g) = load(&graph_path) else {
        return Ok(ExitCode::FAILURE);
    };
    let mut derived = g.clone();
    let mut fifos = vec![];
    let step_dir = tempfile_dir()?;
    let mut replayed = vec![];
    for n in g.nodes() {
        let id = n.id.as_str();
        if !n.is_source()
            || !n
                .outputs
                .keys()
                .any(|o| recorded.contains(&format!("{id}/{o}")))
        {
            continue;
        }
        let mut replay = NodeSpec::new(id, "gradeflow-replay");
        // Outputs that were not recorded are dropped, unless something consumes them.
        for (o, spec) in &n.outputs {
            let port = format!("{id}/{o}");
            if recorded.contains(&port) {
                replay.outputs.insert(o.clone(), spec.clone());
            } else if !g.consumers(id, o).is_empty() {
                bail!(
                    "{}: {port} is consumed in {} but was not recorded (recorded: {})",
                    recording.display(),
                    graph_path.display(),
                    recorded.join(", ")
                );
            }
        }
        derived.replace_node(replay)?;
        derived.set_param(id, "path", recording.display().to_string())?;
        derived.set_param(id, "speed", args.speed)?;
        derived.set_param(id, "loop", args.looping)?;
        derived.set_param(id, "retime", !args.original_times)?;
        if args.step {
            let fifo = step_dir.join(format!("{id}.step"));
            make_fifo(&fifo)?;
            derived.set_param(id, "step", fifo.display().to_string())?;
            fifos.push(fifo);
        }
        replayed.push(id.to_string());
    }
    if replayed.is_empty() {
        bail!(
            "{}: none of its sources were recorded (recorded: {})",
            graph_path.display(),
            recorded.join(", ")
        );
    }
    eprintln!(
        "replaying {} from {}",
        replayed.join(", "),
        recording.display()
    );
    if let Some(out) = &args.record {
        let ports: Vec<String> = recorded
            .iter()
            .filter(|p| split_port(p).and_then(|(n, o)| g.output(n, o)).is_some())
            .cloned()
            .collect();
        add_recorder(&mut derived, &ports, &absolute(out)?, true, 8, None)?;
    }
    if !fifos.is_empty() {
        forward_steps(fifos);
        eprintln!("stepping: press Enter for each frame");
    }
    let result = run_derived(&derived, "replay", &args.run);
    let _ = std::fs::remove_dir_all(&step_dir);
    result
}

fn tempfile_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("gradeflow-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(dir)
}

fn make_fifo(path: &Path) -> Result<()> {
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes())?;
    // SAFETY: a valid NUL-terminated path; mkfifo only creates a file.
    if unsafe { libc::mkfifo(c.as_ptr(), 0o600) } != 0 {
        bail!(
            "cannot create {}: {}",
            path.display(),
            std::io::Error::last_os_error()
        );
    }
    Ok(())
}

/// Every line on standard input releases one frame on every replay node.
fn forward_steps(fifos: Vec<PathBuf>) {
    std::thread::spawn(move || {
        use std::io::{BufRead, Write};
        // Opening a FIFO for writing waits until its replay node opens it for reading.
        let mut pipes: Vec<std::fs::File> = fifos
            .iter()
            .filter_map(|f| std::fs::OpenOptions::new().write(true).open(f).ok())
            .collect();
        for line in std::io::stdin().lock().lines() {
            if line.is_err() {
                return;
            }
            pipes.retain_mut(|p| p.write_all(b"\n").is_ok());
        }
    });
}

pub fn compare(args: CompareArgs) -> Result<ExitCode> {
    let result = cmp::compare(&args.a, &args.b, &args.topics)?;
    if result.is_empty() {
        bail!("no tensor topics to compare");
    }
    println!(
        "{:<20} {:>8} {:>8} {:>8} {:>9} {:>11} {:>9} {:>10} {:>10}",
        "topic",
        "frames a",
        "frames b",
        "matched",
        "identical",
        "elems diff",
        "NaN diff",
        "max |a-b|",
        "mean |a-b|"
    );
    let mut ok = true;
    for (topic, c) in &result {
        println!(
            "{topic:<20} {:>8} {:>8} {:>8} {:>9} {:>11} {:>9} {:>10.3e} {:>10.3e}",
            c.frames_a,
            c.frames_b,
            c.matched,
            c.identical,
            c.elements_differing,
            c.nan_mismatch,
            c.max_abs_diff,
            c.mean_abs_diff
        );
        if c.mismatched > 0 {
            println!("  {} frames differ in dtype, shape or flags", c.mismatched);
        }
        ok &= c.within(args.tolerance);
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&result)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if !ok {
        eprintln!(
            "recordings differ beyond {} (NaN against a number always differs), or share no frames, on some topic",
            args.tolerance
        );
    }
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
