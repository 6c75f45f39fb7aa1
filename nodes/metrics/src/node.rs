//! The `gradeflow-metrics` node: scores every connected depth prediction against the
//! camera's ground truth, per frame, and keeps running medians with IQR per method and
//! smoke condition.
//!
//! Inputs: `depth` (ground truth), `intrinsics`, optional `smoke` (the IR reading sets the
//! condition), and any number of predictions — every other input, named after the method —
//! with, for a method that gives one, its per-pixel uncertainty (σ in metres, an input the
//! `uncertainty` param names).
//! With `score_every = n` only frames whose id is a multiple of n are scored and published.
//! Output `metrics`: one JSON document per scored frame (UTF-8 bytes): the frame's metrics per
//! method, its condition, and the running medians of its condition.
//!
//! The node is its [`contract`], its validation hook [`validate`] (what `gradeflow check`
//! asks and the start runs) and its body [`run`].

use crate::lpips_param;
use crate::summary::{GroupSummary, Summary};
use crate::{Intrinsics, MetricsConfig, Truth, evaluate_against, uncertainty_against};
use gradeflow_core::graph::NodeSpec;
use gradeflow_core::prelude::*;
use gradeflow_eval::{Condition, FrameRecord, Group, Metric};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

const LOG_EVERY: Duration = Duration::from_secs(5);

/// What the node publishes per frame: the record `frames.jsonl` holds, and the running
/// medians of the frame's condition.
#[derive(Serialize)]
struct FrameReport<'a> {
    #[serde(flatten)]
    record: &'a FrameRecord,
    running: BTreeMap<&'a str, BTreeMap<&'static str, GroupSummary>>,
}

/// The node's params.
#[derive(Params)]
pub struct MetricsParams {
    /// SSIM/GE normalise by [0, max]; a missing prediction pixel counts as max
    #[param(above = 0.0, default = 11.18)]
    pub max_depth_m: f32,
    /// score the frames whose id is a multiple of n; the others are received, counted and
    /// left unscored (1: every frame, as an evaluation needs)
    #[param(min = 1.0, default = 1)]
    pub score_every: u64,
    /// CD and MHD back-project every n-th row and column
    #[param(min = 1.0, default = 2)]
    pub cloud_stride: usize,
    /// IR readings below this are clear air (the simulator's baseline is 400)
    #[param(min = 0.0, default = 500.0)]
    pub clear_below_ir: f32,
    /// LPIPS ONNX network (inputs in0, in1 [1, 3, H, W] in [-1, 1]); empty: LPIPS unavailable
    #[param(path)]
    pub lpips: Option<PathBuf>,
    /// append every frame's document to this JSON-lines file (what `gradeflow eval` reads)
    #[param(default)]
    pub frames: String,
    /// write the final medians and IQRs per method and condition to this JSON file
    #[param(default)]
    pub report: String,
    /// frame ids whose ground truth and predictions are kept as .npy in `keep_dir` (what
    /// `gradeflow eval` draws its gallery from)
    #[param(default)]
    pub keep: Vec<u64>,
    /// where the kept frames go: `<keep_dir>/<frame id>/<input>.npy`, f32 [H, W]
    #[param(default)]
    pub keep_dir: String,
    /// method → the input holding its per-pixel uncertainty (σ, metres, [H, W]), scored by
    /// how well it ranks the method's errors; such inputs are not methods
    #[param(default)]
    pub uncertainty: BTreeMap<String, String>,
}

/// What the node accepts and produces: any inputs (the ground truth and the predictions,
/// by name), one JSON document per frame.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-metrics",
        "MAE, AbsRel, SSIM, LPIPS, CD, MHD and GE of each prediction, per smoke condition",
    )
    .any_inputs()
    .params::<MetricsParams>()
    .output(
        PortContract::new("metrics")
            .dtype(DType::U8)
            .shape(vec![Dim::Symbol("N".into())]),
    )
}

/// The graph entry checked: the LPIPS network, when the `lpips` param names one, read and
/// checked against its contract.
pub struct Validated {
    lpips: Option<lpips_param::Checked>,
}

/// What the node needs from its graph entry before the first frame: the ground truth
/// connected, at least one method, and the LPIPS network (when configured) read and checked.
pub fn validate(entry: &NodeEntry) -> Result<Validated, Refusal> {
    for name in ["depth", "intrinsics"] {
        if entry.upstream(name).is_none() {
            return Err(Refusal::input(name, "the ground truth must be connected"));
        }
    }
    let p = entry.params::<MetricsParams>()?;
    let methods = methods(entry.spec(), &p.uncertainty);
    for (method, sigma) in &p.uncertainty {
        if !methods.contains(method) {
            return Err(Refusal::param(
                "uncertainty",
                format!(
                    "`{method}` is not a method input (methods: {})",
                    methods.join(", ")
                ),
            ));
        }
        if entry.upstream(sigma).is_none() {
            return Err(Refusal::param(
                "uncertainty",
                format!("`{method}`'s uncertainty input `{sigma}` is not connected"),
            ));
        }
    }
    if methods.is_empty() {
        return Err(Refusal {
            key: Some("inputs".into()),
            message:
                "no prediction connected: connect each method's depth as an input named after it"
                    .into(),
        });
    }
    let lpips = match p.lpips {
        Some(path) => Some(lpips_param::Checked::read(&path)?),
        None => None,
    };
    Ok(Validated { lpips })
}

/// The inputs that are predictions to score, named after their method: all but the ground
/// truth and the methods' uncertainties.
fn methods(spec: &NodeSpec, uncertainty: &BTreeMap<String, String>) -> Vec<String> {
    spec.inputs
        .keys()
        .filter(|k| !gradeflow_eval::NOT_METHODS.contains(&k.as_str()))
        .filter(|k| !uncertainty.values().any(|sigma| sigma == *k))
        .cloned()
        .collect()
}

/// Score every frame until the inputs end, publishing its document (and appending its
/// record to `frames`), then write the final `report`.
pub fn run(ctx: &mut NodeContext, validated: Validated) -> Result<()> {
    let p: MetricsParams = ctx.params()?;
    let config = MetricsConfig {
        max_depth_m: p.max_depth_m,
        cloud_stride: p.cloud_stride,
    };
    let clear_below = p.clear_below_ir;
    let score_every = p.score_every;
    let mut unscored = 0u64;
    let (report_path, frames_path) = (p.report, p.frames);
    if !p.keep.is_empty() && p.keep_dir.is_empty() {
        return Err(Error::Param {
            name: "keep_dir".into(),
            message: "`keep` names frames to keep: give the directory they go to".into(),
        });
    }
    let (keep, keep_dir) = (p.keep, PathBuf::from(p.keep_dir));
    let mut frames_out = if frames_path.is_empty() {
        None
    } else {
        let file = std::fs::File::create(&frames_path).map_err(|e| Error::Param {
            name: "frames".into(),
            message: format!("cannot create {frames_path}: {e}"),
        })?;
        Some(std::io::LineWriter::new(file))
    };
    let mut lpips = match validated.lpips {
        Some(l) => Some(l.into_runner()?),
        None => {
            tracing::info!("no LPIPS network configured: LPIPS is reported as unavailable");
            None
        }
    };
    let uncertainty = p.uncertainty;
    let methods = methods(ctx.spec(), &uncertainty);
    let out = ctx.output("metrics")?;
    let capacity = out.spec().max_bytes;
    let mut summaries: BTreeMap<String, Summary> = BTreeMap::new();
    let mut inputs = ctx.inputs()?;
    let mut last_log = Instant::now();
    while let Some(set) = inputs.recv()? {
        // A live graph scores a sample of frames: the metrics cost most of its CPU.
        if set.frame_id() % score_every != 0 {
            unscored += 1;
            continue;
        }
        let gt = set.get("depth")?;
        let &[h, w] = gt.shape() else {
            return Err(Error::Port(format!(
                "ground truth `depth` must be [H, W], got {:?}",
                gt.shape()
            )));
        };
        let (h, w) = (h as usize, w as usize);
        let k =
            Intrinsics::from_slice(set.get("intrinsics")?.as_slice::<f32>()?).ok_or_else(|| {
                Error::Port("`intrinsics` must be [fx, fy, cx, cy] with fx, fy > 0".into())
            })?;
        let smoke = match set.try_get("smoke") {
            Some(s) => s.as_slice::<f32>()?,
            None => &[],
        };
        let (ir, beta) = (smoke.first().copied(), smoke.get(1).copied());
        let condition = ir.map_or(Condition::Clear, |ir| Condition::from_ir(ir, clear_below));
        let gt = gt.as_slice::<f32>()?;
        if keep.contains(&set.frame_id()) {
            let dir = keep_dir.join(set.frame_id().to_string());
            crate::keep::save(&dir, "depth", gt, [h, w])?;
            for method in &methods {
                if let Some(pred) = set.try_get(method) {
                    crate::keep::save(&dir, method, pred.as_slice::<f32>()?, [h, w])?;
                }
            }
        }
        let truth = Truth::new(gt, [h, w], k, &config);
        let mut frame = BTreeMap::new();
        for method in &methods {
            let Some(pred) = set.try_get(method) else {
                continue;
            };
            if pred.shape() != [h as u64, w as u64] {
                return Err(Error::Port(format!(
                    "prediction `{method}` is {:?}, the ground truth [{h}, {w}]",
                    pred.shape()
                )));
            }
            let pred = pred.as_slice::<f32>()?;
            let mut m = evaluate_against(pred, &truth, &config);
            if let Some(sigma) = uncertainty.get(method) {
                let sigma = set.get(sigma)?;
                if sigma.shape() != [h as u64, w as u64] {
                    return Err(Error::Port(format!(
                        "uncertainty of `{method}` is {:?}, the ground truth [{h}, {w}]",
                        sigma.shape()
                    )));
                }
                m.uncertainty =
                    uncertainty_against(pred, sigma.as_slice::<f32>()?, &truth, &config);
            }
            if let Some(lp) = lpips.as_mut() {
                m.values
                    .set(Metric::Lpips, lp.score(pred, gt, [h, w], &config)?);
            }
            summaries
                .entry(method.clone())
                .or_default()
                .add(condition, &m);
            frame.insert(method.clone(), m);
        }
        let running = summaries
            .iter()
            .map(|(name, s)| {
                let groups = [Group::All, Group::of(condition)]
                    .into_iter()
                    .map(|g| (g.name(), s.group(g)))
                    .collect();
                (name.as_str(), groups)
            })
            .collect();
        let record = FrameRecord {
            frame: set.frame_id(),
            condition,
            ir,
            beta,
            // The split's facts: `gradeflow eval` adds them, this node does not know them.
            building: None,
            episode: None,
            methods: frame,
        };
        let report = FrameReport {
            record: &record,
            running,
        };
        let json = serde_json::to_vec(&report).expect("metrics serialise");
        if capacity.is_some_and(|c| json.len() > c) {
            return Err(Error::Port(format!(
                "a metrics document of {} bytes exceeds the output's max_bytes {}",
                json.len(),
                capacity.unwrap_or_default()
            )));
        }
        out.publish(set.meta(), &[json.len() as u64], |buf| {
            buf.copy_from_slice(&json)
        })?;
        if let Some(f) = frames_out.as_mut() {
            // Without the running medians: eval recomputes them from all frames.
            let line = record.to_line().expect("metrics serialise");
            writeln!(f, "{line}").map_err(|e| Error::Param {
                name: "frames".into(),
                message: format!("cannot write {frames_path}: {e}"),
            })?;
        }
        if last_log.elapsed() >= LOG_EVERY {
            last_log = Instant::now();
            log_medians(&summaries);
        }
    }
    log_medians(&summaries);
    if unscored > 0 {
        tracing::info!("{unscored} frames left unscored (score_every = {score_every})");
    }
    if !report_path.is_empty() {
        write_report(&report_path, &summaries)?;
    }
    Ok(())
}

fn log_medians(summaries: &BTreeMap<String, Summary>) {
    for (name, s) in summaries {
        let all = s.group(Group::All);
        let median = |k: Metric| {
            all.metrics
                .get(k.name())
                .copied()
                .flatten()
                .map_or("n/a".to_string(), |q| format!("{:.3}", q.median))
        };
        tracing::info!(
            "{name}: {} frames ({} flagged), median MAE {} m, SSIM {}, CD {} m², GE {}",
            s.frames(),
            s.flagged(),
            median(Metric::Mae),
            median(Metric::Ssim),
            median(Metric::Chamfer),
            median(Metric::GradientError)
        );
    }
}

fn write_report(path: &str, summaries: &BTreeMap<String, Summary>) -> Result<()> {
    let report: BTreeMap<&str, BTreeMap<&str, _>> = summaries
        .iter()
        .map(|(name, s)| {
            (
                name.as_str(),
                s.groups().into_iter().map(|(g, v)| (g.name(), v)).collect(),
            )
        })
        .collect();
    let json = serde_json::to_string_pretty(&report).expect("report serialises");
    std::fs::write(path, json).map_err(|e| Error::Param {
        name: "report".into(),
        message: format!("cannot write {path}: {e}"),
    })
}
