//! `gradeflow`: check, draw, run and benchmark dataflow graphs.

mod bench;
mod bench_bridge;
mod bench_dora;
mod bench_table;
mod eval;
mod fake_dca1000;
mod monitor;
mod recording;
mod simulate;
mod spectrum;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use gradeflow_core::graph::{Graph, GraphError, check, dot};
use gradeflow_core::supervisor::{self, Outcome, RunOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "gradeflow",
    version,
    about = "Zero-copy tensor dataflow graphs over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

/// How a graph is run: shared by `run`, `record` and `replay`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Sources stop after emitting N frames; the graph drains and exits.
    #[arg(long)]
    frames: Option<u64>,
    /// Stop after this long, e.g. `30s` or `5m`.
    #[arg(long, value_parser = humantime::parse_duration)]
    duration: Option<Duration>,
    /// Write per-node statistics as JSON here at exit.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Seconds between status lines; 0 turns them off.
    #[arg(long, default_value_t = 2.0)]
    status_every: f64,
    /// Grace period for nodes to stop after SIGTERM, in milliseconds.
    #[arg(long, default_value_t = 1500)]
    grace_ms: u64,
    /// Of a graph split across hosts, run this host's nodes (default: `[graph].default_host`).
    #[arg(long)]
    host: Option<String>,
    /// Apply the graph's `[profile.NAME]` to every input (e.g. `live`: bounded latency).
    #[arg(long)]
    profile: Option<String>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate a graph file without starting anything.
    Check {
        graph: PathBuf,
        /// Only check the file itself: skip executables and their contracts.
        #[arg(long)]
        structure_only: bool,
        /// Check the graph as `run --profile NAME` runs it.
        #[arg(long)]
        profile: Option<String>,
    },
    /// Print the graph as Graphviz DOT.
    Graph { graph: PathBuf },
    /// Start every node of the graph and supervise it.
    Run {
        graph: PathBuf,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Run a graph and record chosen edges to an MCAP file.
    Record(recording::RecordArgs),
    /// Replay an MCAP recording in place of the nodes it recorded, through its graph or another.
    Replay(recording::ReplayArgs),
    /// Compare the tensors of two recordings frame by frame.
    Compare(recording::CompareArgs),
    /// Run a graph with a Foxglove WebSocket server showing its images, depth and metrics live.
    View(recording::ViewArgs),
    /// Write a simulated dataset (radar, RGB with and without smoke, depth, smoke readings).
    Simulate(simulate::SimulateArgs),
    /// Score every method of an evaluation graph on a held-out split: tables and plots.
    Eval(eval::EvalArgs),
    /// Convert a raw capture (.bin, red-rover directory, simulated radar.npy) to the fft node's spectrum.
    Spectrum(spectrum::SpectrumArgs),
    /// Stream simulated frames to a capture like a DCA1000 would, optionally with faults.
    FakeDca1000(fake_dca1000::FakeArgs),
    /// Watch a running graph from any machine through its Zenoh bridge.
    Monitor(monitor::MonitorArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: bench::BenchCmd,
    },
    /// Internal: one side of a benchmark, started by `gradeflow bench`.
    #[command(hide = true)]
    BenchPeer(bench::PeerArgs),
}

fn main() -> ExitCode {
    gradeflow_core::logging::init();
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn dispatch(cmd: Cmd) -> Result<ExitCode> {
    match cmd {
        Cmd::Check {
            graph,
            structure_only,
            profile,
        } => Ok(check_cmd(&graph, structure_only, profile.as_deref())),
        Cmd::Graph { graph } => match load(&graph) {
            Some(g) => {
                print!("{}", dot::to_dot(&g));
                Ok(ExitCode::SUCCESS)
            }
            None => Ok(ExitCode::FAILURE),
        },
        Cmd::Run { graph, run } => match load(&graph) {
            Some(g) => run_graph(&g, &run),
            None => Ok(ExitCode::FAILURE),
        },
        Cmd::Record(args) => recording::record(args),
        Cmd::Replay(args) => recording::replay(args),
        Cmd::Compare(args) => recording::compare(args),
        Cmd::View(args) => recording::view(args),
        Cmd::Simulate(args) => simulate::run(args),
        Cmd::Eval(args) => eval::run(args),
        Cmd::Spectrum(args) => spectrum::run(args),
        Cmd::FakeDca1000(args) => fake_dca1000::run(args),
        Cmd::Monitor(args) => monitor::run(args),
        Cmd::Bench { what } => bench::run(what),
        Cmd::BenchPeer(args) => bench::peer(args),
    }
}

/// Check a loaded graph's executables and run it under the supervisor.
fn run_graph(g: &Graph, args: &RunArgs) -> Result<ExitCode> {
    let profiled;
    let g = match &args.profile {
        Some(p) => match g.clone().with_profile(p) {
            Ok(with) => {
                profiled = with;
                &profiled
            }
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(ExitCode::FAILURE);
            }
        },
        None => g,
    };
    let env = check::check_environment(g);
    if env.has_errors() {
        eprintln!("{env}");
        return Ok(ExitCode::FAILURE);
    }
    let opts = RunOptions {
        max_frames: args.frames,
        duration: args.duration,
        status_interval: (args.status_every > 0.0)
            .then(|| Duration::from_secs_f64(args.status_every)),
        grace: Duration::from_millis(args.grace_ms),
        ..RunOptions::default()
    };
    let view = match g.clone().view_for(args.host.as_deref()) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::FAILURE);
        }
    };
    if let Some(h) = view.host() {
        let remote: Vec<&str> = view
            .nodes()
            .filter(|n| n.remote)
            .map(|n| n.id.as_str())
            .collect();
        tracing::info!(
            "host {h:?} of graph {:?}; from other hosts: {}",
            g.name(),
            if remote.is_empty() {
                "none".to_string()
            } else {
                remote.join(", ")
            }
        );
    }
    let (outcome, report) = supervisor::run(&view, &opts)?;
    if let Some(path) = &args.summary {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(match outcome {
        Outcome::Completed | Outcome::Stopped(_) => {
            tracing::info!(
                "graph {:?} {}: {} source frames, {:.1} ms of CPU per frame in all",
                g.name(),
                report.outcome,
                report.source_frames,
                report.cpu_ms_per_frame
            );
            ExitCode::SUCCESS
        }
        Outcome::Failed { node, reason } => {
            eprintln!(
                "error: graph {:?} stopped because node {node:?} failed: {reason}",
                g.name()
            );
            ExitCode::FAILURE
        }
    })
}

/// Load a graph, printing its diagnostics; `None` if it is invalid.
fn load(path: &std::path::Path) -> Option<Graph> {
    match Graph::load(path) {
        Ok(g) => {
            if !g.warnings.0.is_empty() {
                eprintln!("{}", g.warnings);
            }
            Some(g)
        }
        Err(GraphError::Invalid(d)) => {
            eprintln!("{d}");
            None
        }
        Err(e) => {
            eprintln!("error: {e}");
            None
        }
    }
}

fn check_cmd(path: &std::path::Path, structure_only: bool, profile: Option<&str>) -> ExitCode {
    let Some(mut g) = load(path) else {
        return ExitCode::FAILURE;
    };
    if let Some(p) = profile {
        g = match g.with_profile(p) {
            Ok(g) => g,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        };
    }
    if !structure_only {
        let env = check::check_environment(&g);
        if !env.0.is_empty() {
            eprintln!("{env}");
        }
        if env.has_errors() {
            return ExitCode::FAILURE;
        }
    }
    let edges: usize = g
        .nodes()
        .map(|n| n.inputs.values().filter(|i| i.0.from.is_some()).count())
        .sum();
    println!(
        "{}: ok — graph {:?}, {} nodes, {edges} edges",
        path.display(),
        g.name(),
        g.spec.node.len()
    );
    ExitCode::SUCCESS
}
