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
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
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

/// Every frame's metrics, kept by condition.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    by_condition: BTreeMap<Condition, Vec<[Option<f64>; 7]>>,
    flagged: usize,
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
        self.by_condition
            .entry(condition)
            .or_default()
            .push(values(m));
    }

    pub fn frames(&self) -> usize {
        self.by_condition.values().map(Vec::len).sum()
    }

    /// Frames with at least one [`crate::Flag`].
    pub fn flagged(&self) -> usize {
        self.flagged
    }

    pub fn group(&self, g: Group) -> GroupSummary {
        let rows: Vec<&[Option<f64>; 7]> = self
            .by_condition
            .iter()
            .filter(|(c, _)| g.contains(**c))
            .flat_map(|(_, v)| v)
            .collect();
        let metrics = METRICS
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let v: Vec<f64> = rows.iter().filter_map(|r| r[i]).collect();
                (*name, Quartiles::of(&v))
            })
            .collect();
        GroupSummary {
            frames: rows.len(),
            metrics,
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
}
