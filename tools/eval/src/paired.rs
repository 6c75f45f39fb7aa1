//! `--paired A:B`: two methods compared frame by frame (same frames, same conditions), which
//! a table of per-method medians over different frames cannot do.

use crate::bootstrap::{self, RESAMPLES};
use crate::table::{Table, markdown_header};
use crate::{EvalError, Group, Metric, Results};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Indices in `methods` of the two methods of `A:B`.
pub fn pair_of(methods: &[String], spec: &str) -> Result<(usize, usize), EvalError> {
    let index = |name: &str| {
        methods
            .iter()
            .position(|m| m == name)
            .ok_or_else(|| EvalError::UnknownMethod {
                spec: spec.to_string(),
                name: name.to_string(),
                methods: methods.to_vec(),
            })
    };
    match spec.split_once(':') {
        Some((a, b)) if a != b => Ok((index(a)?, index(b)?)),
        _ => Err(EvalError::BadPair {
            spec: spec.to_string(),
        }),
    }
}

/// One row per pair and group: frames, the ratio of A's mean to B's per metric with its
/// 95 % bootstrap interval, and the frames on which A's MAE is higher than B's.
pub fn paired_tables(r: &Results, pairs: &[(usize, usize)]) -> Table {
    let mut csv = String::from("a,b,condition,frames,buildings,episodes,a_mae_higher");
    for k in Metric::ALL {
        let _ = write!(csv, ",{k}_ratio,{k}_lo,{k}_hi");
    }
    csv.push('\n');
    let mut md = String::from(
        "A/B: A's mean over the frames divided by B's, on the same frames; 95 % block-bootstrap interval in brackets (2,000 resamples of whole (building, smoke episode) blocks; of single frames where the records name no building). `MAE higher`: frames on which A's MAE exceeds B's.\n\n",
    );
    markdown_header(
        &mut md,
        &[
            "A / B",
            "condition",
            "frames",
            "buildings",
            "episodes",
            "MAE higher",
        ],
    );
    for &(a, b) in pairs {
        let (na, nb) = (&r.methods[a], &r.methods[b]);
        // Rows by frame id: pairing goes by frame, whatever order the rows came in.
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
            let value = |i: usize, k: Metric| r.rows[i].values.get(k);
            let higher = both
                .iter()
                .filter(|&&(i, j)| {
                    matches!((value(i, Metric::Mae), value(j, Metric::Mae)), (Some(x), Some(y)) if x > y)
                })
                .count();
            let counts = r.counts(a, g);
            let counts = format!("{},{}", counts.buildings, counts.episodes);
            let (cells_csv, cells_md): (Vec<String>, Vec<String>) = Metric::ALL
                .into_iter()
                .map(|k| {
                    let (values, blocks): (Vec<_>, Vec<_>) = both
                        .iter()
                        .filter_map(|&(i, j)| {
                            Some(((value(i, k)?, value(j, k)?), r.rows[i].block_key()))
                        })
                        .unzip();
                    match bootstrap::ratio_of_means(&values, &blocks, RESAMPLES, bootstrap::SEED) {
                        Some(c) => (
                            format!("{:.4},{:.4},{:.4}", c.point, c.lo, c.hi),
                            format!("{:.3} [{:.3}–{:.3}]", c.point, c.lo, c.hi),
                        ),
                        None => ("n/a,n/a,n/a".to_string(), "n/a".to_string()),
                    }
                })
                .unzip();
            let _ = writeln!(
                csv,
                "{na},{nb},{},{},{counts},{higher},{}",
                g.name(),
                both.len(),
                cells_csv.join(",")
            );
            let _ = writeln!(
                md,
                "| {na} / {nb} | {} | {} | {} | {higher} | {} |",
                g.name(),
                both.len(),
                counts.replace(',', " | "),
                cells_md.join(" | ")
            );
        }
    }
    Table { csv, markdown: md }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::Row;
    use crate::{Condition, MetricValues};

    fn mae(v: f64) -> MetricValues {
        let mut values = MetricValues::default();
        values.set(Metric::Mae, Some(v));
        values
    }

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
                r.rows.push(Row {
                    method: m,
                    frame: f,
                    condition,
                    beta: 0.1,
                    block: None,
                    values: mae(if m == 0 { factor * b } else { b }),
                    uncertainty: None,
                });
            }
        }
        r
    }

    #[test]
    fn paired_ratios_go_frame_by_frame() {
        let r = two_methods(50, 1.1, Condition::Heavy);
        let t = paired_tables(&r, &[pair_of(&r.methods, "a:b").unwrap()]);
        let heavy = t.csv.lines().find(|l| l.starts_with("a,b,heavy,")).unwrap();
        assert!(
            heavy.starts_with("a,b,heavy,50,0,0,50,1.1000,1.1000,1.1000,n/a"),
            "{heavy}"
        );
        assert!(!t.csv.contains(",clear,"), "no clear frames: {}", t.csv);
        assert!(
            t.markdown
                .contains("| a / b | smoke | 50 | 0 | 0 | 50 | 1.100 [1.100–1.100] |"),
            "{}",
            t.markdown
        );
    }

    /// Frames in blocks of 10 of two buildings, A = 2B on one block in two and A = B on
    /// the others: the rows count the blocks, and resampling whole blocks widens the
    /// interval against the same frames resampled one by one.
    #[test]
    fn blocks_are_counted_and_resampled_whole() {
        let interval = |blocked: bool| {
            let mut r = two_methods(100, 1.0, Condition::Heavy);
            for row in &mut r.rows {
                let episode = row.frame / 10;
                if blocked {
                    row.block = Some(crate::Block {
                        building: 1000 + episode % 2,
                        episode,
                    });
                }
                if row.method == 0 && episode % 2 == 0 {
                    let v = row.values.get(Metric::Mae).unwrap();
                    row.values = mae(2.0 * v);
                }
            }
            let t = paired_tables(&r, &[(0, 1)]);
            let line = t
                .csv
                .lines()
                .find(|l| l.starts_with("a,b,heavy,"))
                .unwrap()
                .to_string();
            let cells: Vec<String> = line.split(',').map(String::from).collect();
            let lo_hi: (f64, f64) = (cells[8].parse().unwrap(), cells[9].parse().unwrap());
            (cells[4..6].join(","), lo_hi.1 - lo_hi.0)
        };
        let ((blocks, wide), (none, narrow)) = (interval(true), interval(false));
        assert_eq!((blocks.as_str(), none.as_str()), ("2,10", "0,0"));
        assert!(wide > 2.0 * narrow, "{wide} against {narrow}");
    }

    #[test]
    fn frames_only_one_method_scored_are_left_out() {
        let mut r = two_methods(10, 2.0, Condition::Clear);
        // B misses frame 3; A's outlier there must not reach the ratio.
        r.rows.retain(|row| !(row.method == 1 && row.frame == 3));
        r.rows
            .iter_mut()
            .find(|row| row.method == 0 && row.frame == 3)
            .unwrap()
            .values = mae(1000.0);
        let t = paired_tables(&r, &[(0, 1)]);
        let all = t.csv.lines().find(|l| l.starts_with("a,b,all,")).unwrap();
        assert!(
            all.starts_with("a,b,all,9,0,0,9,2.0000,2.0000,2.0000,"),
            "{all}"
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
            let v = row.values.get(Metric::Mae).unwrap();
            row.values = mae(if i % 2 == 0 { v * 1.1 } else { v * 0.9 });
        }
        let t = paired_tables(&r, &[(0, 1)]);
        let cells: Vec<f64> = t
            .csv
            .lines()
            .find(|l| l.starts_with("a,b,medium,"))
            .unwrap()
            .split(',')
            .skip(7)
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
}
