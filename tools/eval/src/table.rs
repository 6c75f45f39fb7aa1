//! The per-method tables: one row per method and group of frames, the median of every metric
//! (CSV) and the same with interquartile ranges (Markdown); and the mean of every metric with
//! its 95 % block-bootstrap interval, what orderings of methods are read from.

use crate::bootstrap::{self, RESAMPLES};
use crate::results::Row;
use crate::{Group, Metric, Quartiles, Results};
use std::fmt::Write as _;

/// One table in both of its forms.
pub struct Table {
    /// Plain numbers, for scripts.
    pub csv: String,
    /// The same rows for reading, with intervals.
    pub markdown: String,
}

/// Decimals that show `x` to `significant` digits (at least 3 decimals, so that metrics of
/// one column line up; GE is ~0.004, where 3 decimals would leave one digit).
pub fn decimals(x: f64, significant: i32) -> usize {
    if x == 0.0 || !x.is_finite() {
        return 3;
    }
    let leading = x.abs().log10().floor() as i32;
    (significant - 1 - leading).clamp(3, 9) as usize
}

/// The metric names joined by `sep`, the numeric columns every table ends with.
pub(crate) fn metric_columns(sep: &str) -> String {
    Metric::ALL.map(Metric::name).join(sep)
}

/// A Markdown table's header: two text columns, then numbers (the given ones, then the
/// metrics).
pub(crate) fn markdown_header(md: &mut String, columns: &[&str]) {
    let _ = writeln!(
        md,
        "| {} | {} |",
        columns.join(" | "),
        metric_columns(" | ")
    );
    let numbers = columns.len() - 2 + Metric::ALL.len();
    let _ = writeln!(md, "|---|---|{}", "---:|".repeat(numbers));
}

/// One row per method and group with frames: medians (CSV), medians with IQRs (Markdown).
pub fn medians(r: &Results) -> Table {
    let mut csv = format!("method,condition,frames,{}\n", metric_columns(","));
    let mut md = String::from(
        "Median per frame, interquartile range in brackets; n/a: not computed (no LPIPS network configured).\n\n",
    );
    markdown_header(&mut md, &["method", "condition", "frames"]);
    method_rows(r, &mut csv, &mut md, |m, g, _, k| {
        let values = r.values(m, k, |row| g.contains(row.condition));
        match Quartiles::of(&values) {
            Some(q) => {
                let d = decimals(q.median, 3);
                (
                    format!("{:.*}", decimals(q.median, 4).max(4), q.median),
                    format!("{:.d$} [{:.d$}–{:.d$}]", q.median, q.q1, q.q3),
                )
            }
            None => ("n/a".into(), "n/a".into()),
        }
    });
    counts_table(r, &mut md);
    Table { csv, markdown: md }
}

/// One row per method and group with frames: the mean of every metric over its frames with a
/// 95 % block-bootstrap interval (whole (building, smoke episode) blocks resampled, as the
/// paired tables do). CSV: mean, lo, hi per metric.
pub fn means(r: &Results) -> Table {
    let mut csv = String::from("method,condition,frames");
    for k in Metric::ALL {
        let _ = write!(csv, ",{k},{k}_lo,{k}_hi");
    }
    csv.push('\n');
    let mut md = String::from(
        "Mean per frame; 95 % block-bootstrap interval in brackets (2,000 resamples of (building, smoke episode) blocks); n/a: not computed.\n\n",
    );
    markdown_header(&mut md, &["method", "condition", "frames"]);
    method_rows(r, &mut csv, &mut md, |_, _, rows, k| {
        let with_value: Vec<_> = rows
            .iter()
            .filter_map(|row| row.values.get(k).map(|v| (v, row.block_key())))
            .collect();
        // A mean is the ratio of means of (value, 1).
        let pairs: Vec<(f64, f64)> = with_value.iter().map(|(v, _)| (*v, 1.0)).collect();
        let blocks: Vec<(u64, u64)> = with_value.iter().map(|(_, b)| *b).collect();
        match bootstrap::ratio_of_means(&pairs, &blocks, RESAMPLES, bootstrap::SEED) {
            Some(i) => {
                let d = decimals(i.point, 3);
                (
                    format!("{},{},{}", i.point, i.lo, i.hi),
                    format!("{:.d$} [{:.d$}–{:.d$}]", i.point, i.lo, i.hi),
                )
            }
            None => ("n/a,n/a,n/a".into(), "n/a".into()),
        }
    });
    Table { csv, markdown: md }
}

/// Every (method, group) with frames as one CSV and one Markdown row: method, group, frames,
/// then `cell(method, group, its rows, metric)` as (CSV, Markdown) per metric.
fn method_rows(
    r: &Results,
    csv: &mut String,
    md: &mut String,
    cell: impl Fn(usize, Group, &[&Row], Metric) -> (String, String),
) {
    for (m, name) in r.methods.iter().enumerate() {
        for g in Group::ALL {
            let rows: Vec<&Row> = r
                .rows
                .iter()
                .filter(|row| row.method == m && g.contains(row.condition))
                .collect();
            if rows.is_empty() {
                continue;
            }
            let (cells_csv, cells_md): (Vec<String>, Vec<String>) = Metric::ALL
                .into_iter()
                .map(|k| cell(m, g, &rows, k))
                .unzip();
            let frames = rows.len();
            let _ = writeln!(csv, "{name},{},{frames},{}", g.name(), cells_csv.join(","));
            let _ = writeln!(
                md,
                "| {name} | {} | {frames} | {} |",
                g.name(),
                cells_md.join(" | ")
            );
        }
    }
}

/// What each group's frames amount to, under a table: buildings and smoke episodes are the
/// units that vary independently, frames within an episode much less so.
fn counts_table(r: &Results, md: &mut String) {
    if r.methods.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "\nFrames per condition, with the buildings and (building, smoke episode) blocks they come from (0: the records name no building):\n\n| condition | frames | buildings | episodes |\n|---|---:|---:|---:|"
    );
    for g in Group::ALL {
        let c = r.counts(0, g);
        if c.frames > 0 {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} |",
                g.name(),
                c.frames,
                c.buildings,
                c.episodes
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Condition, MetricValues};

    #[test]
    fn small_metrics_keep_their_significant_digits() {
        assert_eq!(format!("{:.*}", decimals(0.003372, 3), 0.003372), "0.00337");
        assert_eq!(format!("{:.*}", decimals(0.5884, 3), 0.5884), "0.588");
        assert_eq!(format!("{:.*}", decimals(22.2867, 3), 22.2867), "22.287");
        assert_eq!(decimals(0.0, 3), 3);
    }

    #[test]
    fn rows_per_group_with_medians_iqrs_and_n_a() {
        let mut r = Results {
            methods: vec!["m".into()],
            ..Results::default()
        };
        for (frame, (condition, mae)) in [
            (Condition::Clear, 1.0),
            (Condition::Heavy, 2.0),
            (Condition::Heavy, 4.0),
        ]
        .into_iter()
        .enumerate()
        {
            let mut values = MetricValues::default();
            values.set(Metric::Mae, Some(mae));
            r.rows.push(Row {
                method: 0,
                frame: frame as u64,
                condition,
                beta: 0.0,
                block: Some(crate::Block {
                    building: 1000,
                    episode: frame.min(1) as u64,
                }),
                values,
                uncertainty: None,
            });
        }
        let t = medians(&r);
        let lines: Vec<&str> = t.csv.lines().collect();
        assert_eq!(
            lines[0],
            "method,condition,frames,MAE,AbsRel,SSIM,LPIPS,CD,MHD,GE"
        );
        assert_eq!(lines[1], "m,all,3,2.0000,n/a,n/a,n/a,n/a,n/a,n/a");
        assert_eq!(lines[2], "m,clear,1,1.0000,n/a,n/a,n/a,n/a,n/a,n/a");
        assert_eq!(lines[3], "m,smoke,2,3.0000,n/a,n/a,n/a,n/a,n/a,n/a");
        assert_eq!(lines.len(), 5, "no light or medium rows: {}", t.csv);
        assert!(
            t.markdown
                .contains("| m | heavy | 2 | 3.000 [2.500–3.500] | n/a |"),
            "{}",
            t.markdown
        );
        // Both heavy frames are one episode of one building.
        assert!(
            t.markdown.contains("| heavy | 2 | 1 | 1 |"),
            "{}",
            t.markdown
        );
        assert!(t.markdown.contains("| all | 3 | 1 | 2 |"), "{}", t.markdown);

        let means = means(&r);
        let lines: Vec<&str> = means.csv.lines().collect();
        assert!(lines[0].starts_with("method,condition,frames,MAE,MAE_lo,MAE_hi,AbsRel"));
        // Mean MAE over all three frames, 7/3; its interval spans the block means 1 and 3.
        let all: Vec<f64> = lines[1]
            .split(',')
            .skip(3)
            .take(3)
            .map(|x| x.parse().unwrap())
            .collect();
        assert!((all[0] - 7.0 / 3.0).abs() < 1e-12, "{}", lines[1]);
        assert!(
            all[1] >= 1.0 && all[2] <= 3.0 && all[1] < all[0] && all[0] < all[2],
            "{all:?}"
        );
        assert!(
            means
                .markdown
                .contains("| m | clear | 1 | 1.000 [1.000–1.000] | n/a |"),
            "{}",
            means.markdown
        );
    }
}
