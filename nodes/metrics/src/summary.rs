//! Running medians and interquartile ranges of each metric, per smoke condition.

use gradeflow_eval::{Condition, FrameMetrics, Group, Metric, Quartiles};
use serde::Serialize;
use std::collections::BTreeMap;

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
    /// Per metric, its values in ascending order (`f64::total_cmp`).
    values: BTreeMap<Metric, Vec<f64>>,
}

/// One group's running quartiles, as the node's documents and report give them.
#[derive(Debug, Clone, Serialize)]
pub struct GroupSummary {
    /// Frames in the group so far.
    pub frames: usize,
    /// By metric name (the report's keys), every metric, `None` where it has no values.
    pub metrics: BTreeMap<&'static str, Option<Quartiles>>,
}

impl Summary {
    /// Count a frame of stratum `condition` with metrics `m` in every group it belongs to.
    pub fn add(&mut self, condition: Condition, m: &FrameMetrics) {
        if !m.flags.is_empty() {
            self.flagged += 1;
        }
        for (group, sorted) in Group::ALL.iter().zip(&mut self.groups) {
            if !group.contains(condition) {
                continue;
            }
            sorted.frames += 1;
            for (k, x) in m.values.iter() {
                let v = sorted.values.entry(k).or_default();
                v.insert(v.partition_point(|y| y.total_cmp(&x).is_le()), x);
            }
        }
    }

    /// Frames added so far.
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

    /// The quartiles of every metric over group `g`'s frames.
    pub fn group(&self, g: Group) -> GroupSummary {
        let sorted = self.group_values(g);
        GroupSummary {
            frames: sorted.frames,
            metrics: Metric::ALL
                .into_iter()
                .map(|k| {
                    let v = sorted.values.get(&k).map_or(&[][..], Vec::as_slice);
                    (k.name(), Quartiles::of_sorted(v))
                })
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
    use gradeflow_eval::MetricValues;

    #[test]
    fn running_quartiles_equal_those_of_all_values_of_the_group() {
        let mut summary = Summary::default();
        let mut seen: Vec<(Condition, MetricValues)> = vec![];
        // A fixed pseudo-random sequence with repeated values, one metric missing at times.
        let mut x: u64 = 12345;
        for i in 0..500 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let condition = Condition::ALL[(x >> 60) as usize % 4];
            let v = ((x >> 40) % 97) as f64 / 10.0;
            let mut m = FrameMetrics::default();
            m.values.set(Metric::Mae, Some(v));
            m.values.set(Metric::Ssim, Some(1.0 - v / 10.0));
            m.values.set(Metric::Chamfer, (i % 3 != 0).then_some(v * v));
            summary.add(condition, &m);
            seen.push((condition, m.values));
        }
        for g in Group::ALL {
            let rows: Vec<_> = seen.iter().filter(|(c, _)| g.contains(*c)).collect();
            let got = summary.group(g);
            assert_eq!(got.frames, rows.len(), "{g:?}");
            for k in Metric::ALL {
                let v: Vec<f64> = rows.iter().filter_map(|(_, r)| r.get(k)).collect();
                assert_eq!(got.metrics[k.name()], Quartiles::of(&v), "{g:?} {k}");
            }
        }
        assert_eq!(summary.group(Group::All).metrics["LPIPS"], None);
        assert_eq!(summary.frames(), 500);
    }
}
