//! How well a method's per-pixel uncertainty ranks its own errors, per frame: the
//! sparsification curve (the MAE of the pixels kept as the most uncertain are removed), the
//! same curve for the oracle ordering by true error, and the Spearman rank correlation of σ
//! with |error| (Ilg et al. 2018; Poggi et al. 2020). From the curves: AUSE, the area
//! between the σ curve and the oracle's, against the area a random ordering leaves (its
//! expected curve is flat at the full MAE), and the MAE at 90, 75 and 50 % coverage.

use crate::bootstrap::{self, Interval, RESAMPLES};
use crate::table::{Table, decimals};
use crate::{Group, Results};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// The fractions of pixels removed, most uncertain first, at which the curves are sampled:
/// 0, 5, …, 95 %.
pub const FRACTIONS: [f64; 20] = {
    let mut f = [0.0; 20];
    let mut i = 0;
    while i < 20 {
        f[i] = i as f64 * 0.05;
        i += 1;
    }
    f
};

/// The coverages (fraction of pixels kept) tables report the MAE at.
pub const COVERAGES: [f64; 4] = [1.0, 0.9, 0.75, 0.5];

/// One method's uncertainty on one frame, over the pixels with ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sparsification {
    /// Spearman rank correlation of σ with |error| (ties take their mean rank).
    pub spearman: f64,
    /// `by_sigma[i]`: MAE (m) of the pixels left after removing the fraction `FRACTIONS[i]`
    /// with the largest σ.
    pub by_sigma: Vec<f64>,
    /// The same, removing the largest errors first: the best any ordering can do.
    pub oracle: Vec<f64>,
}

impl Sparsification {
    /// The curves and the correlation of `sigma` against `error` (one value per pixel
    /// with ground truth). A missing σ (NaN) ranks as the most uncertain. `None` for fewer
    /// than 20 pixels, too few to sample the curve at every fraction.
    pub fn of(sigma: &[f32], error: &[f32]) -> Option<Sparsification> {
        assert_eq!(sigma.len(), error.len(), "one σ per error");
        let n = sigma.len();
        if n < FRACTIONS.len() {
            return None;
        }
        let sigma: Vec<f32> = sigma
            .iter()
            .map(|s| if s.is_nan() { f32::INFINITY } else { *s })
            .collect();
        let curve = |key: &[f32]| {
            // Most certain first; removing the largest keys is keeping a prefix.
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| key[a].total_cmp(&key[b]));
            let mut prefix = vec![0.0f64; n + 1];
            for (i, &p) in order.iter().enumerate() {
                prefix[i + 1] = prefix[i] + error[p] as f64;
            }
            FRACTIONS
                .iter()
                .map(|f| {
                    let kept = ((1.0 - f) * n as f64).round().max(1.0) as usize;
                    prefix[kept] / kept as f64
                })
                .collect::<Vec<f64>>()
        };
        Some(Sparsification {
            spearman: pearson(&ranks(&sigma), &ranks(error)),
            by_sigma: curve(&sigma),
            oracle: curve(error),
        })
    }

    /// Area between the σ curve and the oracle's over the sampled fractions (trapezoids);
    /// 0 when σ orders the errors perfectly.
    pub fn ause(&self) -> f64 {
        area(&self.by_sigma, &self.oracle)
    }

    /// The same area for a random ordering, whose expected curve is flat at the full MAE:
    /// the baseline an uncertainty must beat to say anything.
    pub fn ause_random(&self) -> f64 {
        let flat = vec![self.by_sigma[0]; self.by_sigma.len()];
        area(&flat, &self.oracle)
    }

    /// The MAE of the most certain `coverage` of the pixels (one of [`COVERAGES`]).
    pub fn mae_at_coverage(&self, coverage: f64) -> f64 {
        let i = FRACTIONS
            .iter()
            .position(|f| (1.0 - f - coverage).abs() < 1e-9)
            .expect("a coverage on the sampled grid");
        self.by_sigma[i]
    }
}

/// ∫ (a − b) over [`FRACTIONS`] by trapezoids.
fn area(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(a, b)| a - b).collect();
    d.windows(2)
        .zip(FRACTIONS.windows(2))
        .map(|(d, f)| 0.5 * (d[0] + d[1]) * (f[1] - f[0]))
        .sum()
}

/// Ranks from 1, ties sharing their mean rank.
fn ranks(x: &[f32]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && x[order[j + 1]] == x[order[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0 + 1.0;
        for &o in &order[i..=j] {
            r[o] = mean;
        }
        i = j + 1;
    }
    r
}

/// Pearson correlation; 0 where either side is constant (nothing to rank).
fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa == 0.0 || sbb == 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// The uncertainty table, one row per method that gives an uncertainty and group of frames
/// (`None` when no method does): the mean Spearman correlation, AUSE against a random
/// ordering's, the MAE at each of [`COVERAGES`] (means over frames of the curves) and the
/// ratio of the MAE at 75 % coverage to the full MAE. Intervals: 95 % block bootstrap over
/// (building, smoke episode), as the paired tables.
pub fn table(r: &Results) -> Option<Table> {
    let coverage_columns: Vec<String> = COVERAGES
        .iter()
        .map(|c| format!("MAE@{:.0}%", 100.0 * c))
        .collect();
    let mut csv = format!(
        "method,condition,frames,spearman,spearman_lo,spearman_hi,ause,ause_random,ause_over_random,ause_over_random_lo,ause_over_random_hi,{},mae75_over_mae100,mae75_over_mae100_lo,mae75_over_mae100_hi\n",
        coverage_columns
            .join(",")
            .replace('@', "_at_")
            .replace('%', "")
    );
    let mut md = String::from(
        "Per frame over the pixels with ground truth: Spearman(σ, |error|), AUSE (area between the sparsification curve and the oracle's, removing 0–95 % of pixels, most uncertain first) and the same area for a random ordering; MAE (m) of the most certain pixels at each coverage. Means over frames; 95 % block-bootstrap intervals in brackets (2,000 resamples of (building, smoke episode) blocks).\n\n",
    );
    let _ = writeln!(
        md,
        "| method | condition | frames | Spearman | AUSE | AUSE random | AUSE / random | {} | MAE@75% / MAE@100% |",
        coverage_columns.join(" | ")
    );
    let _ = writeln!(md, "|---|---|{}", "---:|".repeat(6 + COVERAGES.len()));
    let mut any = false;
    for (m, name) in r.methods.iter().enumerate() {
        for g in Group::ALL {
            let rows: Vec<(&Sparsification, (u64, u64))> = r
                .rows
                .iter()
                .filter(|row| row.method == m && g.contains(row.condition))
                .filter_map(|row| row.uncertainty.as_ref().map(|u| (u, row.block_key())))
                .collect();
            if rows.is_empty() {
                continue;
            }
            any = true;
            let blocks: Vec<(u64, u64)> = rows.iter().map(|(_, b)| *b).collect();
            let ratio = |f: &dyn Fn(&Sparsification) -> (f64, f64)| -> Interval {
                let pairs: Vec<(f64, f64)> = rows.iter().map(|(u, _)| f(u)).collect();
                bootstrap::ratio_of_means(&pairs, &blocks, RESAMPLES, bootstrap::SEED)
                    .expect("rows are not empty")
            };
            let mean = |f: &dyn Fn(&Sparsification) -> f64| {
                rows.iter().map(|(u, _)| f(u)).sum::<f64>() / rows.len() as f64
            };
            let spearman = ratio(&|u| (u.spearman, 1.0));
            let (ause, random) = (mean(&|u| u.ause()), mean(&|u| u.ause_random()));
            let over_random = ratio(&|u| (u.ause(), u.ause_random()));
            let at: Vec<f64> = COVERAGES
                .iter()
                .map(|&c| mean(&|u| u.mae_at_coverage(c)))
                .collect();
            let kept = ratio(&|u| (u.mae_at_coverage(0.75), u.mae_at_coverage(1.0)));
            let cell = |i: Interval| {
                let d = decimals(i.point, 3);
                format!("{:.d$} [{:.d$}–{:.d$}]", i.point, i.lo, i.hi)
            };
            let num = |x: f64| format!("{x:.*}", decimals(x, 3));
            let full = |i: Interval| format!("{},{},{}", i.point, i.lo, i.hi);
            let at_csv: Vec<String> = at.iter().map(f64::to_string).collect();
            let _ = writeln!(
                csv,
                "{name},{},{},{},{ause},{random},{},{},{}",
                g.name(),
                rows.len(),
                full(spearman),
                full(over_random),
                at_csv.join(","),
                full(kept)
            );
            let at_md: Vec<String> = at.iter().map(|&x| num(x)).collect();
            let _ = writeln!(
                md,
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |",
                g.name(),
                rows.len(),
                cell(spearman),
                num(ause),
                num(random),
                cell(over_random),
                at_md.join(" | "),
                cell(kept)
            );
        }
    }
    any.then_some(Table { csv, markdown: md })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn errors(n: usize) -> Vec<f32> {
        (0..n).map(|i| ((i * 37) % n) as f32 / n as f32).collect()
    }

    #[test]
    fn a_sigma_that_is_the_error_is_the_oracle() {
        let e = errors(1000);
        let s = Sparsification::of(&e, &e).unwrap();
        assert!((s.spearman - 1.0).abs() < 1e-12);
        assert_eq!(s.by_sigma, s.oracle);
        assert_eq!(s.ause(), 0.0);
        assert!(s.ause_random() > 0.1, "{}", s.ause_random());
        // Errors uniform on [0, 1): keeping the smallest half leaves a mean of ¼.
        assert!((s.mae_at_coverage(0.5) - 0.25).abs() < 1e-3);
        assert!((s.mae_at_coverage(1.0) - 0.4995).abs() < 1e-9);
    }

    #[test]
    fn a_reversed_sigma_is_worse_than_random_and_an_unrelated_one_is_random() {
        let e = errors(1000);
        let reversed: Vec<f32> = e.iter().map(|x| -x).collect();
        let s = Sparsification::of(&reversed, &e).unwrap();
        assert!((s.spearman + 1.0).abs() < 1e-12);
        assert!(s.ause() > s.ause_random());
        assert!(s.mae_at_coverage(0.5) > s.mae_at_coverage(1.0));
        // Constant σ: all ties, no correlation; the stable sort keeps pixel order, which is
        // unrelated to these errors, so the curve stays near the full MAE.
        let flat = Sparsification::of(&vec![0.3; 1000], &e).unwrap();
        assert_eq!(flat.spearman, 0.0);
        assert!((flat.ause() - flat.ause_random()).abs() < 0.02 * flat.ause_random());
    }

    #[test]
    fn missing_sigma_ranks_most_uncertain_and_tiny_frames_have_no_curve() {
        let e = [0.1, 0.2, 0.3, 5.0].repeat(10);
        let mut sigma: Vec<f32> = e.clone();
        for (s, e) in sigma.iter_mut().zip(&e) {
            if *e == 5.0 {
                *s = f32::NAN;
            }
        }
        let s = Sparsification::of(&sigma, &e).unwrap();
        assert_eq!(
            s.by_sigma, s.oracle,
            "NaN σ goes first, as the largest errors do"
        );
        assert!(Sparsification::of(&e[..19], &e[..19]).is_none());
    }

    #[test]
    fn the_table_has_a_row_per_method_with_an_uncertainty_and_none_without() {
        use crate::results::Row;
        use crate::{Condition, MetricValues};
        let e = errors(400);
        let exact = Sparsification::of(&e, &e).unwrap();
        let mut r = Results {
            methods: vec!["grade".into(), "cfar".into()],
            rows: vec![],
        };
        for frame in 0..6u64 {
            for method in 0..2 {
                r.rows.push(Row {
                    method,
                    frame,
                    condition: if frame < 3 {
                        Condition::Clear
                    } else {
                        Condition::Heavy
                    },
                    beta: 0.0,
                    block: None,
                    values: MetricValues::default(),
                    uncertainty: (method == 0).then(|| exact.clone()),
                });
            }
        }
        let t = table(&r).unwrap();
        let rows: Vec<&str> = t.csv.lines().skip(1).collect();
        // grade: all, clear, smoke, heavy (the groups with frames); cfar has no uncertainty.
        assert_eq!(rows.len(), 4, "{}", t.csv);
        assert!(rows.iter().all(|l| l.starts_with("grade,")));
        let all: Vec<&str> = rows[0].split(',').collect();
        assert_eq!(&all[..3], ["grade", "all", "6"]);
        assert_eq!(
            all[3].parse::<f64>().unwrap(),
            1.0,
            "Spearman of an exact σ"
        );
        assert_eq!(all[6].parse::<f64>().unwrap(), 0.0, "AUSE of an exact σ");
        assert_eq!(all[8].parse::<f64>().unwrap(), 0.0, "AUSE over random");
        assert!(
            t.markdown.contains("| grade | heavy | 3 |"),
            "{}",
            t.markdown
        );
        for row in &mut r.rows {
            row.uncertainty = None;
        }
        assert!(table(&r).is_none());
    }
}
