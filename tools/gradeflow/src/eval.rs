//! `gradeflow eval`: run an evaluation graph over a held-out split and turn the metrics
//! node's per-frame results into the paper's tables (Markdown and CSV) and plots (PNG and
//! SVG): the CDF of each metric per method, and each metric against smoke density. With
//! `--paired A:B` it also compares two methods frame by frame (same frames, same conditions),
//! which a table of per-method medians over different frames cannot.

use anyhow::{Context, Result, bail};
use gradeflow_core::graph::{Graph, check};
use gradeflow_core::supervisor::{self, Outcome, RunOptions};
use gradeflow_metrics::Condition;
use gradeflow_metrics::summary::{Group, METRICS, Quartiles};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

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

#[derive(Deserialize)]
struct FrameLine {
    frame: u64,
    condition: Condition,
    beta: Option<f64>,
    methods: BTreeMap<String, BTreeMap<String, serde_json::Value>>,
}

/// Every frame's value of every metric, per method.
#[derive(Default)]
struct Results {
    /// Methods in the order the metrics node lists them.
    methods: Vec<String>,
    rows: Vec<Row>,
}

/// One method's metrics on one frame.
struct Row {
    /// Index in [`Results::methods`].
    method: usize,
    frame: u64,
    condition: Condition,
    /// Mean smoke extinction along the view (1/m).
    beta: f64,
    /// Indexed like [`METRICS`].
    values: [Option<f64>; 7],
}

pub fn run(args: EvalArgs) -> Result<std::process::ExitCode> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let out = args.out.canonicalize()?;
    let frames_path = match &args.from_frames {
        Some(p) => p.clone(),
        None => {
            let path = out.join("frames.jsonl");
            run_graph(&args, &out, &path)?;
            path
        }
    };
    let results = read_frames(&frames_path)?;
    if results.rows.is_empty() {
        bail!("{}: no frames were scored", frames_path.display());
    }
    let (csv, markdown) = tables(&results);
    std::fs::write(out.join("table.csv"), &csv)?;
    std::fs::write(out.join("table.md"), &markdown)?;
    plots(&results, &out)?;
    println!("{markdown}");
    if !args.paired.is_empty() {
        let pairs = args
            .paired
            .iter()
            .map(|p| pair_of(&results.methods, p))
            .collect::<Result<Vec<_>>>()?;
        let (csv, markdown) = paired_tables(&results, &pairs);
        std::fs::write(out.join("paired.csv"), &csv)?;
        std::fs::write(out.join("paired.md"), &markdown)?;
        println!("{markdown}");
    }
    println!(
        "{} frames × {} methods; tables and plots in {}",
        results.rows.len() / results.methods.len().max(1),
        results.methods.len(),
        out.display()
    );
    Ok(std::process::ExitCode::SUCCESS)
}

/// Point the graph at the split and the output files, run it with a progress bar.
fn run_graph(args: &EvalArgs, out: &Path, frames_path: &Path) -> Result<()> {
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
                        .filter(|k| !gradeflow_metrics::NOT_METHODS.contains(&k.as_str()))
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
            (Some(d), None) => gradeflow_dataset::FrameArray::open(&d.join("depth.npy"))?.frames(),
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

fn read_frames(path: &Path) -> Result<Results> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut r = Results::default();
    for (i, line) in text.lines().enumerate() {
        let f: FrameLine = serde_json::from_str(line)
            .with_context(|| format!("{}:{}: not a metrics record", path.display(), i + 1))?;
        for (name, values) in &f.methods {
            let m = match r.methods.iter().position(|x| x == name) {
                Some(m) => m,
                None => {
                    r.methods.push(name.clone());
                    r.methods.len() - 1
                }
            };
            r.rows.push(Row {
                method: m,
                frame: f.frame,
                condition: f.condition,
                beta: f.beta.unwrap_or(0.0),
                values: METRICS.map(|k| values.get(k).and_then(|v| v.as_f64())),
            });
        }
    }
    Ok(r)
}

fn quartiles(
    r: &Results,
    method: usize,
    group: Group,
    metric: usize,
) -> (usize, Option<Quartiles>) {
    let rows: Vec<_> = r
        .rows
        .iter()
        .filter(|row| row.method == method && group.contains(row.condition))
        .collect();
    let values: Vec<f64> = rows.iter().filter_map(|row| row.values[metric]).collect();
    (rows.len(), Quartiles::of(&values))
}

/// Decimals that show `x` to `significant` digits (at least 3 decimals, so that metrics of
/// one column line up; GE is ~0.004, where 3 decimals would leave one digit).
fn decimals(x: f64, significant: i32) -> usize {
    if x == 0.0 || !x.is_finite() {
        return 3;
    }
    let leading = x.abs().log10().floor() as i32;
    (significant - 1 - leading).clamp(3, 9) as usize
}

/// A Markdown table's header: two text columns, then numbers (the given ones, then METRICS).
fn markdown_header(md: &mut String, columns: &[&str]) {
    let _ = writeln!(md, "| {} | {} |", columns.join(" | "), METRICS.join(" | "));
    let numbers = columns.len() - 2 + METRICS.len();
    let _ = writeln!(md, "|---|---|{}", "---:|".repeat(numbers));
}

/// One row per method and condition: the CSV the issue names, and the same as Markdown with
/// IQRs.
fn tables(r: &Results) -> (String, String) {
    let mut csv = format!("method,condition,frames,{}\n", METRICS.join(","));
    let mut md = String::from(
        "Median per frame, interquartile range in brackets; n/a: not computed (no LPIPS network configured).\n\n",
    );
    markdown_header(&mut md, &["method", "condition", "frames"]);
    for (m, name) in r.methods.iter().enumerate() {
        for g in Group::ALL {
            let (frames, _) = quartiles(r, m, g, 0);
            if frames == 0 {
                continue;
            }
            let cells: Vec<(String, String)> = (0..METRICS.len())
                .map(|k| match quartiles(r, m, g, k).1 {
                    Some(q) => {
                        let d = decimals(q.median, 3);
                        (
                            format!("{:.*}", decimals(q.median, 4).max(4), q.median),
                            format!("{:.d$} [{:.d$}–{:.d$}]", q.median, q.q1, q.q3),
                        )
                    }
                    None => ("n/a".into(), "n/a".into()),
                })
                .collect();
            let _ = writeln!(
                csv,
                "{name},{},{frames},{}",
                g.name(),
                cells
                    .iter()
                    .map(|c| c.0.as_str())
                    .collect::<Vec<_>>()
                    .join(",")
            );
            let _ = writeln!(
                md,
                "| {name} | {} | {frames} | {} |",
                g.name(),
                cells
                    .iter()
                    .map(|c| c.1.as_str())
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
    }
    (csv, md)
}

/// Indices in `methods` of the two methods of `A:B`.
fn pair_of(methods: &[String], spec: &str) -> Result<(usize, usize)> {
    let index = |name: &str| {
        methods.iter().position(|m| m == name).with_context(|| {
            format!(
                "--paired {spec}: no method `{name}` (the graph scores {})",
                methods.join(", ")
            )
        })
    };
    match spec.split_once(':') {
        Some((a, b)) if a != b => Ok((index(a)?, index(b)?)),
        _ => bail!("--paired {spec}: expected two different methods as A:B"),
    }
}

/// Bootstrap resamples behind each interval; the seed is fixed so a table reproduces.
const BOOTSTRAP: usize = 2000;

/// One row per pair and condition: frames, the ratio of A's mean to B's per metric with its
/// 95 % bootstrap interval, and the frames on which A's MAE is higher than B's.
fn paired_tables(r: &Results, pairs: &[(usize, usize)]) -> (String, String) {
    use rand::{Rng, SeedableRng};
    let mut csv = String::from("a,b,condition,frames,a_mae_higher");
    for k in METRICS {
        let _ = write!(csv, ",{k}_ratio,{k}_lo,{k}_hi");
    }
    csv.push('\n');
    let mut md = String::from(
        "A/B: A's mean over the frames divided by B's, on the same frames; 95 % bootstrap interval (2,000 resamples of frames) in brackets. `MAE higher`: frames on which A's MAE exceeds B's.\n\n",
    );
    markdown_header(&mut md, &["A / B", "condition", "frames", "MAE higher"]);
    for &(a, b) in pairs {
        let (na, nb) = (&r.methods[a], &r.methods[b]);
        let of = |m: usize| -> BTreeMap<u64, usize> {
            (0..r.rows.len())
                .filter(|&i| r.rows[i].method == m)
                .map(|i| (r.rows[i].frame, i))
                .collect()
        };
        let (rows_a, rows_b) = (of(a), of(b));
        for g in Group::ALL {
            let both: Vec<(usize, usize)> = rows_a
                .iter()
                .filter(|&(_, &i)| g.contains(r.rows[i].condition))
                .filter_map(|(f, &i)| rows_b.get(f).map(|&j| (i, j)))
                .collect();
            if both.is_empty() {
                continue;
            }
            let higher = both
                .iter()
                .filter(|&&(i, j)| matches!((r.rows[i].values[0], r.rows[j].values[0]), (Some(x), Some(y)) if x > y))
                .count();
            let mut cells_csv = Vec::new();
            let mut cells_md = Vec::new();
            for k in 0..METRICS.len() {
                let values: Vec<(f64, f64)> = both
                    .iter()
                    .filter_map(|&(i, j)| Some((r.rows[i].values[k]?, r.rows[j].values[k]?)))
                    .collect();
                let ratio = |idx: &mut dyn Iterator<Item = usize>| {
                    let (sa, sb) = idx.fold((0.0, 0.0), |(sa, sb), i| {
                        (sa + values[i].0, sb + values[i].1)
                    });
                    sa / sb
                };
                if values.is_empty() {
                    cells_csv.push("n/a,n/a,n/a".to_string());
                    cells_md.push("n/a".to_string());
                    continue;
                }
                let point = ratio(&mut (0..values.len()));
                let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
                let mut boot: Vec<f64> = (0..BOOTSTRAP)
                    .map(|_| {
                        ratio(&mut (0..values.len()).map(|_| rng.random_range(0..values.len())))
                    })
                    .collect();
                boot.sort_by(f64::total_cmp);
                let (lo, hi) = (boot[BOOTSTRAP / 40], boot[BOOTSTRAP - 1 - BOOTSTRAP / 40]);
                cells_csv.push(format!("{point:.4},{lo:.4},{hi:.4}"));
                cells_md.push(format!("{point:.3} [{lo:.3}–{hi:.3}]"));
            }
            let _ = writeln!(
                csv,
                "{na},{nb},{},{},{higher},{}",
                g.name(),
                both.len(),
                cells_csv.join(",")
            );
            let _ = writeln!(
                md,
                "| {na} / {nb} | {} | {} | {higher} | {} |",
                g.name(),
                both.len(),
                cells_md.join(" | ")
            );
        }
    }
    (csv, md)
}

/// Metrics that get plots, with their axis labels.
const PLOTTED: [(usize, &str); 6] = [
    (0, "MAE (m)"),
    (1, "AbsRel"),
    (2, "SSIM"),
    (4, "Chamfer distance (m²)"),
    (5, "Modified Hausdorff distance (m)"),
    (6, "gradient error"),
];

fn plots(r: &Results, out: &Path) -> Result<()> {
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        include_bytes!("../assets/DejaVuSans.ttf"),
    )
    .map_err(|_| anyhow::anyhow!("the embedded font does not load"))?;
    for (k, label) in PLOTTED {
        let name = METRICS[k];
        for ext in ["png", "svg"] {
            let cdf = out.join(format!("cdf_{name}.{ext}"));
            let smoke = out.join(format!("{name}_vs_smoke.{ext}"));
            let size = (800, 500);
            let drawn = if ext == "png" {
                draw_both(
                    BitMapBackend::new(&cdf, size).into_drawing_area(),
                    BitMapBackend::new(&smoke, size).into_drawing_area(),
                    r,
                    k,
                    label,
                )
            } else {
                draw_both(
                    SVGBackend::new(&cdf, size).into_drawing_area(),
                    SVGBackend::new(&smoke, size).into_drawing_area(),
                    r,
                    k,
                    label,
                )
            };
            drawn.map_err(|e| anyhow::anyhow!("plotting {name}: {e}"))?;
        }
    }
    Ok(())
}

type PlotResult = Result<(), Box<dyn std::error::Error>>;

fn color(i: usize) -> RGBColor {
    const COLORS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    COLORS[i % COLORS.len()]
}

/// The CDF plot and the smoke-density plot of metric `k`, on one kind of backend.
fn draw_both<DB: DrawingBackend>(
    cdf: DrawingArea<DB, Shift>,
    smoke: DrawingArea<DB, Shift>,
    r: &Results,
    k: usize,
    label: &str,
) -> PlotResult
where
    DB::ErrorType: 'static,
{
    draw_cdf(cdf, r, k, label)?;
    draw_vs_smoke(smoke, r, k, label)
}

fn draw_cdf<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    r: &Results,
    k: usize,
    label: &str,
) -> PlotResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let per_method: Vec<Vec<f64>> = (0..r.methods.len())
        .map(|m| {
            let mut v: Vec<f64> = r
                .rows
                .iter()
                .filter(|row| row.method == m)
                .filter_map(|row| row.values[k])
                .collect();
            v.sort_by(f64::total_cmp);
            v
        })
        .collect();
    let mut all: Vec<f64> = per_method.iter().flatten().copied().collect();
    all.sort_by(f64::total_cmp);
    // The 99th percentile keeps a few outliers from squashing the curves.
    let p99 = all.get(((all.len().max(1) - 1) as f64 * 0.99) as usize);
    let (lo, hi) = match (all.first(), p99) {
        (Some(&lo), Some(&hi)) if lo.is_finite() && hi > lo => (lo, hi),
        _ => (0.0, 1.0),
    };
    let mut chart = ChartBuilder::on(&root);
    chart
        .caption(format!("CDF of {label} per frame"), ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(52);
    // Errors an order of magnitude apart (CFAR's CD is ~60× the learned models') would share
    // a few pixels on a linear axis. SSIM is a similarity in [-1, 1] and stays linear.
    if METRICS[k] != "SSIM" && lo > 0.0 && hi / lo > 10.0 {
        let x = (lo..hi).log_scale();
        cdf_curves(
            &mut chart,
            x,
            &per_method,
            r,
            hi,
            &format!("{label} (log scale)"),
        )?;
    } else {
        cdf_curves(&mut chart, lo..hi, &per_method, r, hi, label)?;
    }
    root.present()?;
    Ok(())
}

/// One curve per method (values sorted, clipped at `hi`) on x axis `x`.
fn cdf_curves<DB, X>(
    builder: &mut ChartBuilder<'_, '_, DB>,
    x: X,
    per_method: &[Vec<f64>],
    r: &Results,
    hi: f64,
    x_desc: &str,
) -> PlotResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = builder.build_cartesian_2d(x, 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("fraction of frames")
        .draw()?;
    for (m, v) in per_method.iter().enumerate() {
        if v.is_empty() {
            continue;
        }
        let n = v.len() as f64;
        let c = color(m);
        chart
            .draw_series(LineSeries::new(
                v.iter()
                    .enumerate()
                    .map(|(i, &x)| (x.min(hi), (i + 1) as f64 / n)),
                c.stroke_width(2),
            ))?
            .label(r.methods[m].as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// β bins: clear air, then four equal bins up to the simulator's peak extinction.
const BETA_EDGES: [f64; 5] = [0.0, 0.08, 0.16, 0.24, 0.32];

fn draw_vs_smoke<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    r: &Results,
    k: usize,
    label: &str,
) -> PlotResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let bin = |beta: f64| -> usize {
        if beta <= 0.0 {
            0
        } else {
            1 + BETA_EDGES[1..]
                .iter()
                .position(|&e| beta <= e)
                .unwrap_or(BETA_EDGES.len() - 2)
        }
    };
    let bins = BETA_EDGES.len();
    let mut stats: Vec<Vec<Option<Quartiles>>> = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for m in 0..r.methods.len() {
        let row: Vec<Option<Quartiles>> = (0..bins)
            .map(|b| {
                let v: Vec<f64> = r
                    .rows
                    .iter()
                    .filter(|row| row.method == m && bin(row.beta) == b)
                    .filter_map(|row| row.values[k])
                    .collect();
                Quartiles::of(&v)
            })
            .collect();
        for q in row.iter().flatten() {
            lo = lo.min(q.q1);
            hi = hi.max(q.q3);
        }
        stats.push(row);
    }
    if !(lo.is_finite() && hi > lo) {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = 0.05 * (hi - lo);
    let labels = ["clear", "≤0.08", "0.08–0.16", "0.16–0.24", "0.24–0.32"];
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{label} against smoke density (median, IQR)"),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(52)
        .build_cartesian_2d(-0.5..(bins as f64 - 0.5), (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_labels(bins)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                labels[i as usize].to_string()
            } else {
                String::new()
            }
        })
        .x_desc("mean extinction β along the view (1/m)")
        .y_desc(label)
        .draw()?;
    let methods = r.methods.len() as f64;
    for (m, row) in stats.iter().enumerate() {
        let c = color(m);
        let x = |b: usize| b as f64 + 0.5 * ((m as f64 + 0.5) / methods - 0.5);
        let points: Vec<(f64, Quartiles)> = row
            .iter()
            .enumerate()
            .filter_map(|(b, q)| q.map(|q| (x(b), q)))
            .collect();
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|(x, q)| (*x, q.median)),
                c.stroke_width(2),
            ))?
            .label(r.methods[m].as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(
            points
                .iter()
                .map(|(x, q)| ErrorBar::new_vertical(*x, q.q1, q.median, q.q3, c.filled(), 6)),
        )?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two methods over frames 0..n; B's MAE is `b(f)` and A's `factor × b(f)`.
    fn two_methods(n: u64, factor: f64, condition: Condition) -> Results {
        let mut r = Results {
            methods: vec!["a".into(), "b".into()],
            ..Results::default()
        };
        // B's rows come in reverse frame order: pairing must go by frame id, not by position.
        for (m, frames) in [(0, (0..n).collect::<Vec<_>>()), (1, (0..n).rev().collect())] {
            for f in frames {
                let b = 0.2 + f as f64 * 0.01;
                let mae = if m == 0 { factor * b } else { b };
                r.rows.push(Row {
                    method: m,
                    frame: f,
                    condition,
                    beta: 0.1,
                    values: [Some(mae), None, None, None, None, None, None],
                });
            }
        }
        r
    }

    #[test]
    fn paired_ratios_go_frame_by_frame() {
        let r = two_methods(50, 1.1, Condition::Heavy);
        let (csv, md) = paired_tables(&r, &[pair_of(&r.methods, "a:b").unwrap()]);
        let heavy = csv.lines().find(|l| l.starts_with("a,b,heavy,")).unwrap();
        assert!(
            heavy.starts_with("a,b,heavy,50,50,1.1000,1.1000,1.1000,n/a"),
            "{heavy}"
        );
        assert!(!csv.contains(",clear,"), "no clear frames: {csv}");
        assert!(
            md.contains("| a / b | smoke | 50 | 50 | 1.100 [1.100–1.100] |"),
            "{md}"
        );
    }

    #[test]
    fn paired_interval_covers_noise_and_names_unknown_methods() {
        let mut r = two_methods(200, 1.0, Condition::Medium);
        // A is ±10 % of B, alternating: the ratio is near 1 and its interval straddles it.
        for (i, row) in r
            .rows
            .iter_mut()
            .enumerate()
            .filter(|(_, row)| row.method == 0)
        {
            let mae = row.values[0].unwrap();
            row.values[0] = Some(if i % 2 == 0 { mae * 1.1 } else { mae * 0.9 });
        }
        let (csv, _) = paired_tables(&r, &[(0, 1)]);
        let cells: Vec<f64> = csv
            .lines()
            .find(|l| l.starts_with("a,b,medium,"))
            .unwrap()
            .split(',')
            .skip(5)
            .take(3)
            .map(|c| c.parse().unwrap())
            .collect();
        assert!(
            cells[1] < 1.0 && cells[2] > 1.0 && cells[2] - cells[1] < 0.1,
            "{cells:?}"
        );
        let e = pair_of(&r.methods, "a:grade").unwrap_err().to_string();
        assert!(
            e.contains("no method `grade` (the graph scores a, b)"),
            "{e}"
        );
        assert!(pair_of(&r.methods, "a").is_err() && pair_of(&r.methods, "a:a").is_err());
    }

    #[test]
    fn small_metrics_keep_their_significant_digits() {
        assert_eq!(format!("{:.*}", decimals(0.003372, 3), 0.003372), "0.00337");
        assert_eq!(format!("{:.*}", decimals(0.5884, 3), 0.5884), "0.588");
        assert_eq!(format!("{:.*}", decimals(22.2867, 3), 22.2867), "22.287");
        assert_eq!(decimals(0.0, 3), 3);
    }
}
