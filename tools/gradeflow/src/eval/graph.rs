//! Running the evaluation graph: pointed at the split and the output files, with a progress
//! bar.

use super::EvalArgs;
use anyhow::{Context, Result, bail};
use gradeflow_core::graph::{Graph, check};
use gradeflow_core::supervisor::{self, Outcome, RunOptions};
use gradeflow_eval::paired::pair_of;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Point the graph at the split and the output files, run it with a progress bar.
pub(super) fn run_graph(args: &EvalArgs, out: &Path, frames_path: &Path) -> Result<()> {
    let text = std::fs::read_to_string(&args.graph)
        .with_context(|| format!("cannot read {}", args.graph.display()))?;
    let mut doc: toml::Table = toml::from_str(&text).with_context(|| {
        format!(
            "{}: invalid TOML (run `gradeflow check` on it)",
            args.graph.display()
        )
    })?;
    let nodes = doc
        .get_mut("node")
        .and_then(|n| n.as_array_mut())
        .with_context(|| format!("{}: no [[node]]", args.graph.display()))?;
    let (mut sources, mut scorers) = (0, 0);
    let mut methods: Vec<String> = Vec::new();
    let mut split_dir = None;
    for node in nodes.iter_mut().filter_map(|n| n.as_table_mut()) {
        let exec = node
            .get("exec")
            .and_then(|e| e.as_str())
            .unwrap_or_default()
            .to_string();
        if exec == "gradeflow-metrics" {
            methods = node
                .get("inputs")
                .and_then(|i| i.as_table())
                .map(|i| {
                    i.keys()
                        .filter(|k| !gradeflow_eval::NOT_METHODS.contains(&k.as_str()))
                        .cloned()
                        .collect()
                })
                .unwrap_or_default();
        }
        let params = node
            .entry("params")
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .context("`params` must be a table")?;
        match exec.as_str() {
            "gradeflow-dataset" => {
                sources += 1;
                if let Some(d) = &args.data {
                    let d = d
                        .canonicalize()
                        .with_context(|| format!("{}", d.display()))?;
                    params.insert("path".into(), d.display().to_string().into());
                }
                split_dir = params
                    .get("path")
                    .and_then(|p| p.as_str())
                    .map(PathBuf::from);
            }
            "gradeflow-metrics" => {
                scorers += 1;

                params.insert("frames".into(), frames_path.display().to_string().into());
                params.insert(
                    "report".into(),
                    out.join("report.json").display().to_string().into(),
                );
            }
            _ => {}
        }
    }
    // A graph without a dataset node evaluates whatever its sources give: a replayed MCAP
    // session (`gradeflow-replay`), live hardware, the simulator.
    if scorers != 1 || sources > 1 || (sources == 0 && args.data.is_some()) {
        bail!(
            "{}: an evaluation graph needs one gradeflow-metrics node and at most one gradeflow-dataset node, which --data needs (found {scorers} and {sources})",
            args.graph.display()
        );
    }
    // A misspelt method fails now, not after the whole split has been scored.
    for spec in &args.paired {
        pair_of(&methods, spec).with_context(|| args.graph.display().to_string())?;
    }
    // Written next to the original so its relative paths (models, data) still resolve.
    let dir = args.graph.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(".eval-{}.toml", std::process::id()));
    std::fs::write(&tmp, toml::to_string(&doc)?)?;
    let graph = Graph::load(&tmp);
    let result = (|| -> Result<()> {
        let graph = graph.map_err(|e| anyhow::anyhow!("{e}"))?;
        let env = check::check_environment(&graph);
        if env.has_errors() {
            bail!("{env}");
        }
        let split = split_dir.map(|p| graph.dir().join(p));
        let total = match (&split, args.frames) {
            (_, Some(n)) => n,
            (Some(d), None) => {
                let depth = d.join(gradeflow_dataset::format::Array::Depth.file());
                gradeflow_dataset::FrameArray::open(&depth)?.frames()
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
        Ok(())
    })();
    let _ = std::fs::remove_file(&tmp);
    result
}

fn count_lines(path: &Path) -> u64 {
    std::fs::read(path).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count() as u64)
}
