//! Running the evaluation graph: derived from the user's graph through the typed edit API
//! (pointed at the split and the output files), checked like any graph, and run with a
//! progress bar.

use super::EvalArgs;
use super::gallery::{self, Plan};
use anyhow::{Context, Result, anyhow, bail};
use gradeflow_core::graph::{Graph, check};
use gradeflow_core::supervisor::{self, Outcome, RunOptions};
use gradeflow_eval::paired::pair_of;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The executable that scores the methods.
const METRICS_EXEC: &str = "gradeflow-metrics";
/// The executable that replays a split, whose `path` `--data` replaces.
const DATASET_EXEC: &str = "gradeflow-dataset";

/// The ids of the nodes running `exec`.
fn nodes_running(g: &Graph, exec: &str) -> Vec<String> {
    g.nodes()
        .filter(|n| n.exec.as_str() == exec)
        .map(|n| n.id.to_string())
        .collect()
}

/// The split a dataset node replays: its directory and the index its frame 0 is.
pub(super) struct Split {
    pub dir: PathBuf,
    pub start: u64,
    /// The gallery's frames, whose maps the metrics node keeps.
    pub gallery: Plan,
}

/// The evaluation graph to run, and the split it replays (if it has a dataset node).
fn eval_graph(args: &EvalArgs, out: &Path, frames_path: &Path) -> Result<(Graph, Option<Split>)> {
    let mut g = Graph::load(&args.graph).map_err(|e| anyhow!("{e}"))?;
    let scorers = nodes_running(&g, METRICS_EXEC);
    let sources = nodes_running(&g, DATASET_EXEC);
    // A graph without a dataset node evaluates whatever its sources give: a replayed MCAP
    // session (`gradeflow-replay`), live hardware, the simulator.
    let (scorer, source) = match (scorers.as_slice(), sources.as_slice()) {
        ([scorer], [] | [_]) if !(sources.is_empty() && args.data.is_some()) => {
            (scorer.as_str(), sources.first())
        }
        _ => bail!(
            "{}: an evaluation graph needs one {METRICS_EXEC} node and at most one {DATASET_EXEC} node, which --data needs (found {} and {})",
            args.graph.display(),
            scorers.len(),
            sources.len()
        ),
    };
    let methods: Vec<String> = g
        .node(scorer)
        .expect("found above")
        .inputs
        .keys()
        .filter(|k| !gradeflow_eval::NOT_METHODS.contains(&k.as_str()))
        .cloned()
        .collect();
    // A misspelt method fails now, not after the whole split has been scored.
    for spec in &args.paired {
        pair_of(&methods, spec).with_context(|| args.graph.display().to_string())?;
    }
    if let (Some(source), Some(d)) = (source, &args.data) {
        let d = d
            .canonicalize()
            .with_context(|| format!("{}", d.display()))?;
        g.set_param(source, "path", d.display().to_string())?;
    }
    g.set_param(scorer, "frames", frames_path.display().to_string())?;
    g.set_param(
        scorer,
        "report",
        out.join("report.json").display().to_string(),
    )?;
    let located = source.and_then(|s| {
        let params = &g.node(s)?.params;
        let start = params
            .get("start")
            .and_then(|v| v.as_integer())
            .map_or(0, |v| v as u64);
        Some((g.dir().join(params.get("path")?.as_str()?), start))
    });
    let Some((dir, start)) = located else {
        return Ok((g, None));
    };
    let depth = dir.join(gradeflow_dataset::format::Array::Depth.file());
    let total = gradeflow_dataset::FrameArray::open(&depth)
        .with_context(|| depth.display().to_string())?
        .frames();
    let count = args
        .frames
        .unwrap_or(u64::MAX)
        .min(total.saturating_sub(start));
    let params = &g.node(scorer).expect("found above").params;
    // The metrics node's `clear_below_ir` default, where the graph leaves it out.
    let clear_below = params
        .get("clear_below_ir")
        .and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)))
        .map_or(500.0, |v| v as f32);
    let plan = gallery::plan(&dir, start, count, clear_below)?;
    let keep: Vec<toml::Value> = plan
        .frames()
        .into_iter()
        .map(|f| toml::Value::Integer(f as i64))
        .collect();
    g.set_param(scorer, "keep", keep)?;
    g.set_param(scorer, "keep_dir", Plan::arrays(out).display().to_string())?;
    Ok((
        g,
        Some(Split {
            dir,
            start,
            gallery: plan,
        }),
    ))
}

/// Point the graph at the split and the output files, run it with a progress bar; the
/// split it replayed, if any.
pub(super) fn run_graph(args: &EvalArgs, out: &Path, frames_path: &Path) -> Result<Option<Split>> {
    let (graph, split) = eval_graph(args, out, frames_path)?;
    // Written next to the original so its relative paths (models, data) still resolve.
    let graph = graph.derive("eval").map_err(|e| anyhow!("{e}"))?;
    let env = check::check_environment(&graph);
    if env.has_errors() {
        bail!("{env}");
    }
    let total = match (&split, args.frames) {
        (_, Some(n)) => n,
        (Some(s), None) => {
            let depth = s.dir.join(gradeflow_dataset::format::Array::Depth.file());
            gradeflow_dataset::FrameArray::open(&depth)?
                .frames()
                .saturating_sub(s.start)
        }
        (None, None) => 0,
    };
    let opts = RunOptions {
        max_frames: args.frames,
        status_interval: None,
        ..RunOptions::default()
    };
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template(
            "{spinner} scoring [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    let started = Instant::now();
    let (outcome, summary) = std::thread::scope(|s| {
        let runner = s.spawn(|| supervisor::run(&graph, &opts));
        while !runner.is_finished() {
            std::thread::sleep(Duration::from_millis(250));
            bar.set_position(count_lines(frames_path));
        }
        runner.join().expect("supervisor thread")
    })?;
    bar.finish_and_clear();
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    let scored = count_lines(frames_path);
    println!(
        "scored {scored} frames in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    if let Outcome::Failed { node, reason } = outcome {
        bail!("node {node:?} failed: {reason}");
    }
    if scored < total {
        bail!(
            "only {scored} of {total} frames were scored (see {}/summary.json)",
            out.display()
        );
    }
    Ok(split)
}

fn count_lines(path: &Path) -> u64 {
    std::fs::read(path).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count() as u64)
}
