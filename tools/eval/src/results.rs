//! Every frame's value of every metric, per method: the records of a `frames.jsonl` laid out
//! for tabulating.

use crate::{
    Block, Condition, EvalError, FrameRecord, Group, Metric, MetricValues, Sparsification,
};
use std::collections::BTreeSet;
use std::path::Path;

/// The rows of every method, with the method names they index.
#[derive(Debug, Default)]
pub struct Results {
    /// Methods in the order the records first list them.
    pub methods: Vec<String>,
    /// One row per method and frame, in record order.
    pub rows: Vec<Row>,
}

/// One method's metrics on one frame.
#[derive(Debug, Clone)]
pub struct Row {
    /// Index in [`Results::methods`].
    pub method: usize,
    /// The frame id.
    pub frame: u64,
    /// The frame's smoke stratum.
    pub condition: Condition,
    /// Mean smoke extinction along the view (1/m), 0 without a reading.
    pub beta: f64,
    /// The frame's building and smoke episode; `None` where the record has none.
    pub block: Option<Block>,
    /// The method's metrics on the frame.
    pub values: MetricValues,
    /// How its uncertainty ranks its errors, for a method that gives one.
    pub uncertainty: Option<Sparsification>,
}

impl Row {
    /// The row's bootstrap block: its (building, episode), or the frame alone where the
    /// record names none (the i.i.d. bootstrap).
    pub fn block_key(&self) -> (u64, u64) {
        self.block
            .map_or((u64::MAX, self.frame), |b| (b.building, b.episode))
    }
}

/// How many independent-ish units a group of frames holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    /// Distinct buildings (0 where the records name none).
    pub buildings: usize,
    /// Distinct smoke episodes (0 where the records name none).
    pub episodes: usize,
    /// Frames.
    pub frames: usize,
}

impl Results {
    /// Read a `frames.jsonl`, naming the line of a record that does not read.
    pub fn read(path: &Path) -> Result<Results, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|source| EvalError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut r = Results::default();
        for (i, line) in text.lines().enumerate() {
            let record = FrameRecord::from_line(line).map_err(|source| EvalError::Record {
                path: path.to_path_buf(),
                line: i + 1,
                source,
            })?;
            r.push(record);
        }
        Ok(r)
    }

    /// Add one frame's rows, one per method.
    pub fn push(&mut self, record: FrameRecord) {
        let block = record.block();
        for (name, metrics) in record.methods {
            let method = match self.methods.iter().position(|x| *x == name) {
                Some(m) => m,
                None => {
                    self.methods.push(name);
                    self.methods.len() - 1
                }
            };
            self.rows.push(Row {
                method,
                frame: record.frame,
                condition: record.condition,
                beta: record.beta.map_or(0.0, f64::from),
                block,
                values: metrics.values,
                uncertainty: metrics.uncertainty,
            });
        }
    }

    /// The values of `metric` over the rows of `method` that `keep` accepts, in row order.
    pub fn values(&self, method: usize, metric: Metric, keep: impl Fn(&Row) -> bool) -> Vec<f64> {
        self.rows
            .iter()
            .filter(|row| row.method == method && keep(row))
            .filter_map(|row| row.values.get(metric))
            .collect()
    }

    /// Buildings, episodes and frames of `method`'s rows in group `g`.
    pub fn counts(&self, method: usize, g: Group) -> Counts {
        let rows: Vec<&Row> = self
            .rows
            .iter()
            .filter(|row| row.method == method && g.contains(row.condition))
            .collect();
        let blocks: BTreeSet<Block> = rows.iter().filter_map(|row| row.block).collect();
        Counts {
            buildings: blocks
                .iter()
                .map(|b| b.building)
                .collect::<BTreeSet<_>>()
                .len(),
            episodes: blocks.len(),
            frames: rows.len(),
        }
    }

    /// Frames per method (every method scores every frame of an evaluation graph).
    pub fn frames(&self) -> usize {
        self.rows.len() / self.methods.len().max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_line_is_named_by_file_and_line() {
        let dir = std::env::temp_dir().join(format!("gradeflow-eval-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("frames.jsonl");
        let good = r#"{"frame":0,"condition":"clear","methods":{"a":{"valid_pixels":1,"missing_pixels":0,"MAE":0.5,"flags":[]}}}"#;
        std::fs::write(&path, format!("{good}\n{{\"frame\":1}}\n")).unwrap();
        let err = Results::read(&path).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(err, format!("{}:2: not a metrics record", path.display()));
    }

    #[test]
    fn rows_keep_the_first_order_of_methods_and_read_by_metric() {
        let mut r = Results::default();
        for (frame, line) in [
            r#"{"methods":{"b":{"valid_pixels":1,"missing_pixels":0,"MAE":2,"flags":[]},"a":{"valid_pixels":1,"missing_pixels":0,"MAE":1,"SSIM":0.5,"flags":[]}}}"#,
            r#"{"methods":{"a":{"valid_pixels":1,"missing_pixels":0,"MAE":3,"flags":[]},"b":{"valid_pixels":1,"missing_pixels":0,"MAE":4,"flags":[]}}}"#,
        ]
        .iter()
        .enumerate()
        {
            let line = line.replacen('{', &format!("{{\"frame\":{frame},\"condition\":\"heavy\",\"beta\":0.25,"), 1);
            r.push(FrameRecord::from_line(&line).unwrap());
        }
        // The methods map is ordered by name, so `a` comes first.
        assert_eq!(r.methods, ["a", "b"]);
        assert_eq!(r.values(0, Metric::Mae, |_| true), [1.0, 3.0]);
        assert_eq!(r.values(0, Metric::Ssim, |_| true), [0.5]);
        assert_eq!(r.values(1, Metric::Mae, |row| row.frame == 1), [4.0]);
        assert_eq!((r.frames(), r.rows[0].beta), (2, 0.25));
        // No building in these records: each frame is its own block, and none is counted.
        assert_eq!(r.rows[0].block_key(), (u64::MAX, 0));
        let c = r.counts(0, Group::Heavy);
        assert_eq!((c.buildings, c.episodes, c.frames), (0, 0, 2));
    }
}
