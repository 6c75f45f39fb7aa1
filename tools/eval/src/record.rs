//! The per-frame record: what the metrics node publishes and appends to `frames.jsonl` for
//! every frame, and what `gradeflow eval` reads back.

use crate::{Condition, MetricValues, Sparsification};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Why a frame's metrics need care. Serialised as the list of flags in a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Flag {
    /// No pixel has ground truth: no metric exists.
    NoGroundTruth,
    /// Every prediction pixel with ground truth is missing (NaN or infinite).
    EmptyPrediction,
    /// Some prediction pixels with ground truth are missing; they count as the far limit.
    MissingPixels,
    /// The prediction has one value everywhere (its SSIM and GE say little).
    ConstantPrediction,
}

/// One method's metrics on one frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameMetrics {
    /// Pixels with ground truth, the ones every metric is computed on.
    pub valid_pixels: usize,
    /// Of those, the pixels the prediction leaves missing.
    pub missing_pixels: usize,
    /// Every metric's value, keyed by [`crate::Metric::name`] in the record.
    #[serde(flatten)]
    pub values: MetricValues,
    /// Why the values need care; empty for a clean frame.
    pub flags: Vec<Flag>,
    /// How the method's per-pixel uncertainty ranks its errors, for a method that gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<Sparsification>,
}

/// One frame: its stratum, the smoke reading, and every method's metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The frame id the metrics node aligned its inputs on.
    pub frame: u64,
    /// The smoke stratum, from `ir`; clear without a `smoke` input.
    pub condition: Condition,
    /// The IR particle reading the condition comes from (`None` without a `smoke` input).
    pub ir: Option<f32>,
    /// Mean smoke extinction along the view (1/m).
    pub beta: Option<f32>,
    /// The frame's building seed, from the split (`gradeflow eval` adds it after the run;
    /// absent where the source is not a split).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub building: Option<u64>,
    /// The frame's smoke episode ([`crate::episode`]), with `building`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode: Option<u64>,
    /// Per method, named after its input of the metrics node.
    pub methods: BTreeMap<String, FrameMetrics>,
}

impl FrameRecord {
    /// The frame's bootstrap block, where the record has one.
    pub fn block(&self) -> Option<crate::Block> {
        Some(crate::Block {
            building: self.building?,
            episode: self.episode?,
        })
    }

    /// One line of `frames.jsonl`, without the newline. It goes through a JSON value, whose
    /// keys are sorted, so that lines read the same as those of earlier runs
    /// (`docs/eval/frames.jsonl`).
    pub fn to_line(&self) -> serde_json::Result<String> {
        Ok(serde_json::to_value(self)?.to_string())
    }

    /// A line of `frames.jsonl`.
    pub fn from_line(line: &str) -> serde_json::Result<FrameRecord> {
        serde_json::from_str(line)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Metric;

    /// A line as the metrics node wrote it before the record had a type of its own.
    const LINE: &str = r#"{"beta":0.056470587849617004,"condition":"light","frame":0,"ir":1190.5882568359375,"methods":{"cfar":{"AbsRel":4.278763399849135,"CD":26.82933816315071,"GE":0.04470472679340501,"LPIPS":null,"MAE":6.262264429562959,"MHD":3.980506773114906,"SSIM":0.08386063527031497,"flags":["missing_pixels"],"missing_pixels":19151,"valid_pixels":32163}}}"#;

    #[test]
    fn a_line_reads_by_metric_name_and_writes_back_byte_for_byte() {
        let r = FrameRecord::from_line(LINE).unwrap();
        let cfar = &r.methods["cfar"];
        assert_eq!(cfar.values.get(Metric::Mae), Some(6.262264429562959));
        assert_eq!(cfar.values.get(Metric::Chamfer), Some(26.82933816315071));
        assert_eq!(cfar.values.get(Metric::Lpips), None);
        assert_eq!(cfar.flags, [Flag::MissingPixels]);
        assert_eq!(
            (r.condition, r.beta),
            (Condition::Light, Some(0.056470587849617004_f64 as f32))
        );
        assert_eq!(r.to_line().unwrap(), LINE);
    }

    /// `a` and `b` hold the same keys in the same order and the same numbers, to a few ULPs:
    /// serde_json's default float parsing (without `float_roundtrip`) may land one ULP off,
    /// as it did for the reader before the record had a type.
    fn same_json(a: &serde_json::Value, b: &serde_json::Value) -> bool {
        use serde_json::Value;
        match (a, b) {
            (Value::Number(x), Value::Number(y)) => {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                (x - y).abs() <= 4.0 * f64::EPSILON * x.abs().max(y.abs())
            }
            (Value::Array(x), Value::Array(y)) => {
                x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same_json(x, y))
            }
            (Value::Object(x), Value::Object(y)) => {
                x.len() == y.len()
                    && x.iter()
                        .zip(y)
                        .all(|((kx, x), (ky, y))| kx == ky && same_json(x, y))
            }
            (x, y) => x == y,
        }
    }

    /// Every line of the shipped evaluation (`docs/eval/frames.jsonl`, 1,000 frames × 6
    /// methods, written by the metrics node before it used this type) reads, and writes back
    /// with the same keys in the same order and the same values.
    #[test]
    fn the_shipped_frames_round_trip() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/eval/frames.jsonl");
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = 0;
        for (i, line) in text.lines().enumerate() {
            let r = FrameRecord::from_line(line).unwrap_or_else(|e| panic!("line {}: {e}", i + 1));
            let back = r.to_line().unwrap();
            let (a, b): (serde_json::Value, serde_json::Value) = (
                serde_json::from_str(line).unwrap(),
                serde_json::from_str(&back).unwrap(),
            );
            assert!(same_json(&a, &b), "line {}:\n{line}\n{back}", i + 1);
            lines += 1;
        }
        assert_eq!(lines, 1000);
    }

    #[test]
    fn a_methods_uncertainty_round_trips_through_a_line() {
        let e: Vec<f32> = (0..100).map(|i| i as f32 / 100.0).collect();
        let mut r = FrameRecord::from_line(LINE).unwrap();
        let cfar = r.methods.get_mut("cfar").unwrap();
        cfar.uncertainty = Sparsification::of(&e, &e);
        let back = FrameRecord::from_line(&r.to_line().unwrap()).unwrap();
        let (a, b) = (
            r.methods["cfar"].uncertainty.as_ref().unwrap(),
            back.methods["cfar"].uncertainty.as_ref().unwrap(),
        );
        assert_eq!(a.spearman, b.spearman);
        // To a few ULPs, as serde_json parses floats (see `same_json`).
        for (x, y) in a
            .by_sigma
            .iter()
            .chain(&a.oracle)
            .zip(b.by_sigma.iter().chain(&b.oracle))
        {
            assert!((x - y).abs() <= 4.0 * f64::EPSILON * x.abs(), "{x} {y}");
        }
        assert_eq!(back.methods["cfar"].values, r.methods["cfar"].values);
    }

    #[test]
    fn a_record_without_smoke_reads_and_a_bad_one_says_which_key() {
        let r = FrameRecord::from_line(r#"{"frame":3,"condition":"clear","methods":{}}"#).unwrap();
        assert_eq!((r.ir, r.beta, r.block()), (None, None, None));
        let with = FrameRecord::from_line(
            r#"{"building":1006,"condition":"heavy","episode":4,"frame":3,"methods":{}}"#,
        )
        .unwrap();
        let block = with.block().unwrap();
        assert_eq!((block.building, block.episode), (1006, 4));
        assert!(
            with.to_line()
                .unwrap()
                .contains(r#""building":1006,"condition":"heavy","episode":4"#)
        );
        let err = FrameRecord::from_line(r#"{"frame":3,"condition":"foggy","methods":{}}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("foggy"), "{err}");
    }
}
