//! `gradeflow eval`: run an evaluation graph over a held-out split and turn the metrics
//! node's per-frame results into the paper's tables (Markdown and CSV: medians with IQRs,
//! means with block-bootstrap intervals) and plots (PNG and SVG): the CDF of each metric per method, and each metric against smoke density. With
//! `--paired A:B` it also compares two methods frame by frame (same frames, same conditions),
//! which a table of per-method medians over different frames cannot. For a method whose
//! uncertainty the metrics node scores, `uncertainty.{md,csv}` and the sparsification plots.
//!
//! The statistics, tables and plots are `gradeflow-eval`'s; this module parses the arguments,
//! runs the graph and writes the files.

mod blocks;
mod gallery;
mod graph;

use anyhow::{Context, Result, bail};
use gradeflow_eval::{Results, paired, plot, table, uncertainty};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct EvalArgs {
    /// The evaluation graph: its sources (a dataset split, a recording replay, …), the
    /// methods, and a metrics node whose inputs name the methods.
    #[arg(long, default_value = "graphs/eval.toml")]
    graph: PathBuf,
    /// The held-out split (a `gradeflow simulate` directory); replaces the path of the
    /// graph's dataset node.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Where the tables, plots, per-frame results and run summary go.
    #[arg(long, default_value = "eval")]
    out: PathBuf,
    /// Evaluate only the first N frames.
    #[arg(long)]
    frames: Option<u64>,
    /// Tabulate and plot an earlier run's `frames.jsonl` without running the graph.
    #[arg(long)]
    from_frames: Option<PathBuf>,
    /// Compare method A with method B on the same frames (`paired.md`, `paired.csv`): per
    /// condition, the ratio of A's mean to B's for every metric, with a 95 % bootstrap
    /// interval over frames. Repeatable.
    #[arg(long, value_name = "A:B")]
    paired: Vec<String>,
}

pub fn run(args: EvalArgs) -> Result<std::process::ExitCode> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let out = args.out.canonicalize()?;
    let frames_path = match &args.from_frames {
        Some(p) => p.clone(),
        None => {
            let path = out.join("frames.jsonl");
            if let Some(split) = graph::run_graph(&args, &out, &path)? {
                blocks::annotate(&path, &split.dir, split.start)?;
                gallery::draw(&split.gallery, &split.dir, &out)?;
            }
            path
        }
    };
    let results = Results::read(&frames_path)?;
    if results.rows.is_empty() {
        bail!("{}: no frames were scored", frames_path.display());
    }
    let medians = table::medians(&results);
    std::fs::write(out.join("table.csv"), &medians.csv)?;
    std::fs::write(out.join("table.md"), &medians.markdown)?;
    let means = table::means(&results);
    std::fs::write(out.join("means.csv"), &means.csv)?;
    std::fs::write(out.join("means.md"), &means.markdown)?;
    plot::plots(&results, &out)?;
    println!("{}", medians.markdown);
    if let Some(t) = uncertainty::table(&results) {
        std::fs::write(out.join("uncertainty.csv"), &t.csv)?;
        std::fs::write(out.join("uncertainty.md"), &t.markdown)?;
        plot::sparsification(&results, &out)?;
        println!("{}", t.markdown);
    }
    if !args.paired.is_empty() {
        let pairs = args
            .paired
            .iter()
            .map(|p| paired::pair_of(&results.methods, p))
            .collect::<Result<Vec<_>, _>>()?;
        let t = paired::paired_tables(&results, &pairs);
        std::fs::write(out.join("paired.csv"), &t.csv)?;
        std::fs::write(out.join("paired.md"), &t.markdown)?;
        println!("{}", t.markdown);
    }
    println!(
        "{} frames × {} methods; tables and plots in {}",
        results.frames(),
        results.methods.len(),
        out.display()
    );
    Ok(std::process::ExitCode::SUCCESS)
}
