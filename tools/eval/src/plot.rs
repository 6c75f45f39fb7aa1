//! The plots of `gradeflow eval`, PNG and SVG from one drawing code: the CDF of each metric
//! per method, each metric's median and IQR per smoke-density bin, and, for methods that
//! give an uncertainty, the sparsification curves per smoke condition.

use crate::uncertainty::FRACTIONS;
use crate::{EvalError, Group, Metric, Quartiles, Results, Sparsification};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::path::Path;

/// `cdf_<metric>.{png,svg}` and `<metric>_vs_smoke.{png,svg}` in `out` for every plotted
/// metric.
pub fn plots(r: &Results, out: &Path) -> Result<(), EvalError> {
    register_font()?;
    for k in Metric::ALL.into_iter().filter(|k| k.plotted()) {
        let (name, label) = (k.name(), k.label());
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
                    &label,
                )
            } else {
                draw_both(
                    SVGBackend::new(&cdf, size).into_drawing_area(),
                    SVGBackend::new(&smoke, size).into_drawing_area(),
                    r,
                    k,
                    &label,
                )
            };
            drawn.map_err(|e| EvalError::Plot {
                what: k.to_string(),
                message: e.to_string(),
            })?;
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
    k: Metric,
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
    k: Metric,
    label: &str,
) -> PlotResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let per_method: Vec<Vec<f64>> = (0..r.methods.len())
        .map(|m| {
            let mut v = r.values(m, k, |_| true);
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
    // a few pixels on a linear axis. A similarity (SSIM, in [-1, 1]) stays linear.
    if k.lower_is_better() && lo > 0.0 && hi / lo > 10.0 {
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

/// β bins: clear air, then four equal bins up to the simulator's peak extinction (v4: 3 m⁻¹,
/// `gradeflow_camera::MAX_BETA`).
const BETA_EDGES: [f64; 5] = [0.0, 0.75, 1.5, 2.25, 3.0];

fn draw_vs_smoke<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    r: &Results,
    k: Metric,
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
            .map(|b| Quartiles::of(&r.values(m, k, |row| bin(row.beta) == b)))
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
    let labels: Vec<String> = std::iter::once("clear".to_string())
        .chain(BETA_EDGES.windows(2).map(|e| format!("{}–{}", e[0], e[1])))
        .collect();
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

/// `sparsification_<group>.{png,svg}` in `out` for every group of frames in which some method
/// gives an uncertainty: per such method, the mean over frames of its sparsification curve,
/// of the oracle's and of a random ordering's (flat at the full MAE).
pub fn sparsification(r: &Results, out: &Path) -> Result<(), EvalError> {
    register_font()?;
    for g in Group::ALL {
        let curves = mean_curves(r, g);
        if curves.is_empty() {
            continue;
        }
        for ext in ["png", "svg"] {
            let path = out.join(format!("sparsification_{}.{ext}", g.name()));
            let size = (800, 500);
            let drawn = if ext == "png" {
                draw_sparsification(
                    BitMapBackend::new(&path, size).into_drawing_area(),
                    r,
                    g,
                    &curves,
                )
            } else {
                draw_sparsification(
                    SVGBackend::new(&path, size).into_drawing_area(),
                    r,
                    g,
                    &curves,
                )
            };
            drawn.map_err(|e| EvalError::Plot {
                what: format!("sparsification ({})", g.name()),
                message: e.to_string(),
            })?;
        }
    }
    Ok(())
}

/// Per method with an uncertainty in group `g`: (method, mean σ curve, mean oracle curve).
fn mean_curves(r: &Results, g: Group) -> Vec<(usize, Vec<f64>, Vec<f64>)> {
    (0..r.methods.len())
        .filter_map(|m| {
            let us: Vec<_> = r
                .rows
                .iter()
                .filter(|row| row.method == m && g.contains(row.condition))
                .filter_map(|row| row.uncertainty.as_ref())
                .collect();
            if us.is_empty() {
                return None;
            }
            let mean = |pick: fn(&Sparsification) -> &Vec<f64>| -> Vec<f64> {
                (0..FRACTIONS.len())
                    .map(|i| us.iter().map(|u| pick(u)[i]).sum::<f64>() / us.len() as f64)
                    .collect()
            };
            Some((m, mean(|u| &u.by_sigma), mean(|u| &u.oracle)))
        })
        .collect()
}

fn draw_sparsification<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    r: &Results,
    g: Group,
    curves: &[(usize, Vec<f64>, Vec<f64>)],
) -> PlotResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let hi = curves
        .iter()
        .flat_map(|(_, s, o)| s.iter().chain(o))
        .fold(0.0f64, |a, &b| a.max(b));
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Sparsification, {} frames (mean over frames)", g.name()),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..1.0, 0.0..(1.05 * hi.max(1e-6)))?;
    chart
        .configure_mesh()
        .x_desc("fraction of pixels removed, most uncertain first")
        .y_desc("MAE of the pixels kept (m)")
        .draw()?;
    for (m, by_sigma, oracle) in curves {
        let c = color(*m);
        let name = &r.methods[*m];
        let line = |v: &[f64]| -> Vec<(f64, f64)> {
            FRACTIONS.iter().copied().zip(v.iter().copied()).collect()
        };
        chart
            .draw_series(LineSeries::new(line(by_sigma), c.stroke_width(2)))?
            .label(format!("{name}: by σ"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(DashedLineSeries::new(line(oracle), 6, 4, c.stroke_width(1)))?
            .label(format!("{name}: oracle (by true error)"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(1)));
        let flat = vec![by_sigma[0]; FRACTIONS.len()];
        chart
            .draw_series(DashedLineSeries::new(
                line(&flat),
                2,
                4,
                c.mix(0.6).stroke_width(1),
            ))?
            .label(format!("{name}: random order"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.mix(0.6).stroke_width(1))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// The embedded DejaVu Sans as plotters' "sans-serif", for the plots' and the gallery's text.
pub(crate) fn register_font() -> Result<(), EvalError> {
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        include_bytes!("../assets/DejaVuSans.ttf"),
    )
    .map_err(|_| EvalError::Font)
}
