//! Running medians and interquartile ranges of each metric, per smoke condition.

use crate::{Condition, FrameMetrics};
use serde::Serialize;
use std::collections::BTreeMap;

pub const METRICS: [&str; 7] = ["MAE", "AbsRel", "SSIM", "LPIPS", "CD", "MHD", "GE"];

fn values(m: &FrameMetrics) -> [Option<f64>; 7] {
    [
        m.mae,
        m.abs_rel,
        m.ssim,
        m.lpips,
        m.chamfer,
        m.mhd,
        m.gradient_error,
    ]
}

/// Median with the 25th and 75th percentiles (numpy's linear interpolation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quartiles {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
}

impl Quartiles {
    /// `None` for no values.
    pub fn of(values: &[f64]) -> Option<Quartiles> {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        Quartiles::of_sorted(&v)
    }

    /// [`of`](Self::of) for values already in ascending order (`f64::total_cmp`).
    pub fn of_sorted(v: &[f64]) -> Option<Quartiles> {
        if v.is_empty() {
            return None;
        }
        let q = |p: f64| {
            let x = p * (v.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x.fract());
            if i + 1 < v.len() {
                v[i] + f * (v[i + 1] - v[i])
            } else {
                v[i]
            }
        };
        Some(Quartiles {
            q1: q(0.25),
            median: q(0.5),
            q3: q(0.75),
        })
    }
}

/// A group of frames a table reports: one stratum, smoke (medium and heavy, IR ≥ 2000, as
/// the paper's Table 2), or all frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    All,
    Clear,
    Smoke,
    Light,
    Medium,
    Heavy,
}

impl Group {
    pub const ALL: [Group; 6] = [
        Group::All,
        Group::Clear,
        Group::Smoke,
        Group::Light,
        Group::Medium,
        Group::Heavy,
    ];

    pub fn contains(self, c: Condition) -> bool {
        match self {
            Group::All => true,
            Group::Clear => c == Condition::Clear,
            Group::Smoke => matches!(c, Condition::Medium | Condition::Heavy),
            Group::Light => c == Condition::Light,
            Group::Medium => c == Condition::Medium,
            Group::Heavy => c == Condition::Heavy,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Group::All => "all",
            Group::Clear => "clear",
            Group::Smoke => "smoke",
            Group::Light => "light",
            Group::Medium => "medium",
            Group::Heavy => "heavy",
        }
    }
}

/// Every frame's metrics, kept sorted per group and metric: the node reports running
/// quartiles on every frame, and a sort of the whole history per frame would grow with the
/// run's length (an hour at 10 Hz is 36,000 values per metric) until it broke the frame
/// budget. An insertion moves at most that many values; a lookup is constant.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Indexed like [`Group::ALL`].
    groups: [SortedGroup; 6],
    flagged: usize,
}

#[derive(Debug, Clone, Default)]
struct SortedGroup {
    frames: usize,
    /// Per metric of [`METRICS`], its values in ascending order (`f64::total_cmp`).
    values: [Vec<f64>; 7],
}

#[derive(Debug, Clone, Serialize)]
pub struct GroupSummary {
    pub frames: usize,
    pub metrics: BTreeMap<&'static str, Option<Quartiles>>,
}

impl Summary {
    pub fn add(&mut self, condition: Condition, m: &FrameMetrics) {
        if !m.flags.is_empty() {
            self.flagged += 1;
        }
        let row = values(m);
        for (group, sorted) in Group::ALL.iter().zip(&mut self.groups) {
            if !group.contains(condition) {
                continue;
            }
            sorted.frames += 1;
            for (v, x) in sorted.values.iter_mut().zip(row) {
                if let Some(x) = x {
                    v.insert(v.partition_point(|y| y.total_cmp(&x).is_le()), x);
                }
            }
        }
    }

    pub fn frames(&self) -> usize {
        self.group_values(Group::All).frames
    }

    /// Frames with at least one [`crate::Flag`].
    pub fn flagged(&self) -> usize {
        self.flagged
    }

    fn group_values(&self, g: Group) -> &SortedGroup {
        let i = Group::ALL
            .iter()
            .position(|&x| x == g)
            .expect("in Group::ALL");
        &self.groups[i]
    }

    pub fn group(&self, g: Group) -> GroupSummary {
        let sorted = self.group_values(g);
        GroupSummary {
            frames: sorted.frames,
            metrics: METRICS
                .iter()
                .zip(&sorted.values)
                .map(|(name, v)| (*name, Quartiles::of_sorted(v)))
                .collect(),
        }
    }

    /// All groups with at least one frame.
    pub fn groups(&self) -> Vec<(Group, GroupSummary)> {
        Group::ALL
            .iter()
            .map(|&g| (g, self.group(g)))
            .filter(|(_, s)| s.frames > 0)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartiles_interpolate_like_numpy() {
        // numpy.percentile([1, 2, 3, 4], [25, 50, 75]) = [1.75, 2.5, 3.25]
        let q = Quartiles::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((q.q1, q.median, q.q3), (1.75, 2.5, 3.25));
        assert!(Quartiles::of(&[]).is_none());
    }

    #[test]
    fn running_quartiles_equal_those_of_all_values_of_the_group() {
        let mut summary = Summary::default();
        let mut seen: Vec<(Condition, [Option<f64>; 7])> = vec![];
        // A fixed pseudo-random sequence with repeated values, one metric missing at times.
        let mut x: u64 = 12345;
        for i in 0..500 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let condition = Condition::ALL[(x >> 60) as usize % 4];
            let v = ((x >> 40) % 97) as f64 / 10.0;
            let m = FrameMetrics {
                mae: Some(v),
                ssim: Some(1.0 - v / 10.0),
                chamfer: (i % 3 != 0).then_some(v * v),
                ..FrameMetrics::default()
            };
            summary.add(condition, &m);
            seen.push((condition, values(&m)));
        }
        for g in Group::ALL {
            let rows: Vec<_> = seen.iter().filter(|(c, _)| g.contains(*c)).collect();
            let got = summary.group(g);
            assert_eq!(got.frames, rows.len(), "{g:?}");
            for (k, name) in METRICS.iter().enumerate() {
                let v: Vec<f64> = rows.iter().filter_map(|(_, r)| r[k]).collect();
                assert_eq!(got.metrics[name], Quartiles::of(&v), "{g:?} {name}");
            }
        }
        assert_eq!(summary.frames(), 500);
    }
}
